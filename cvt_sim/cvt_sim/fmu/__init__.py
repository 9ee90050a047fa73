"""The plant as an FMI 3.0 co-simulation FMU (``cvt-sim fmu export``), for masters outside ROS.

* :mod:`.variables`: the FMU's inputs, outputs (the core's scalar record) and parameters (the configuration);
* :mod:`.plant`: the slave, ``Simulator`` behind the FMI calls (pythonfmu3);
* :mod:`.export`: builds the ``.fmu`` (settles once, stores the settled state in the FMU's resources);
* :mod:`.bench`: the FMI layer's cost against ``Simulator.advance`` (``cvt-sim fmu bench``).

pythonfmu3 is imported only by :mod:`.plant`, :mod:`.export` and :mod:`.bench`: importing this package costs nothing.
"""
