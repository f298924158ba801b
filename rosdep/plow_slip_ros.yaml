# rosdep keys that plow_slip_ros needs and the rosdistro's rosdep/python.yaml does not define
# (checked against ros/rosdistro as of 2026-08): pip packages, named after the rosdistro
# convention for pip-only keys. Use them with
#   echo "yaml file://$PWD/rosdep/plow_slip_ros.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-plow-slip-ros.list && rosdep update
# (rosdistro itself has python3-rosbags-pip and python3-hypothesis.)
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  osx:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  fedora:
    pip:
      packages: [dask]
  osx:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  fedora:
    pip:
      packages: [distributed]
  osx:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  fedora:
    pip:
      packages: [pyarrow]
  osx:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
