# rosdep rules for the Python dependencies of cvt_sim that have no key in rosdistro's rosdep/python.yaml.
# Named as rosdep names pip keys (python3-NAME-pip); each installs the PyPI distribution of that name.
# Use it as an extra rosdep source, then `rosdep install` resolves package.xml completely:
#   echo "yaml file://$(realpath cvt_sim/rosdep.yaml)" | sudo tee /etc/ros/rosdep/sources.list.d/50-cvt-sim.list
#   rosdep update && rosdep install --from-paths cvt_sim --ignore-src -y
# Versions tested together are pinned in requirements.txt (pip install -r requirements.txt).
python3-rerun-sdk-pip:
  debian:
    pip:
      packages: [rerun-sdk]
  ubuntu:
    pip:
      packages: [rerun-sdk]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-threadpoolctl-pip:
  debian:
    pip:
      packages: [threadpoolctl]
  ubuntu:
    pip:
      packages: [threadpoolctl]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-pythonfmu3-pip:
  debian:
    pip:
      packages: [pythonfmu3]
  ubuntu:
    pip:
      packages: [pythonfmu3]
python3-fmpy-pip:
  debian:
    pip:
      packages: [fmpy]
  ubuntu:
    pip:
      packages: [fmpy]
