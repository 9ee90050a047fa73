"""ament_python package that also installs with pip (``pip install -e ./cvt_sim``)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "cvt_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["configs/*.yaml", "configs/scenarios/*.yaml", "configs/ros/*.yaml", "configs/tcu/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "rosdep.yaml"]),
        (f"share/{PACKAGE}/configs", glob("cvt_sim/configs/*.yaml")),
        (f"share/{PACKAGE}/configs/ros", glob("cvt_sim/configs/ros/*.yaml")),
        (f"share/{PACKAGE}/configs/scenarios", glob("cvt_sim/configs/scenarios/*.yaml")),
        (f"share/{PACKAGE}/configs/tcu", glob("cvt_sim/configs/tcu/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.xml")),
    ],
    # every third-party import of the package (checked by tests/unit/test_declared_dependencies.py); the
    # versions tested together are pinned in requirements.txt; ROS 2 (rclpy, the message packages) comes from
    # the ROS installation or the ros-jazzy-* wheels
    install_requires=["numpy", "numba", "scipy", "pyyaml", "tqdm", "matplotlib", "rerun-sdk", "pyarrow",
                      "pandas", "dask", "distributed", "threadpoolctl", "mcap", "pythonfmu3", "fmpy"],
    zip_safe=False,
    maintainer="cvt_sim developers",
    description="Discrete-element multibody simulator of a chain-type CVT",
    license="Apache-2.0",
    entry_points={"console_scripts": ["cvt-sim = cvt_sim.cli:main",
                                      # ROS 2 executables (lib/cvt_sim via setup.cfg, so `ros2 run` finds them)
                                      "sim_node = cvt_sim.ros.sim_node:main",
                                      "tcu_node = cvt_sim.ros.tcu_node:main",
                                      "rerun_logger = cvt_sim.ros.rerun_logger:main"]},
)
