# rosdep keys that plow_slip_ros needs and the rosdistro's rosdep files do not define
# (checked against ros/rosdistro 8468e88c, 2026-08; test/data/rosdistro holds the pinned copy and
# test/test_packaging.py checks every key of package.xml against it): pip packages named after
# the rosdistro convention for pip-only keys, and python3-zstandard / python3-lz4, which Debian
# and Ubuntu package under those names (apt) and the rosdistro lacks. Use them with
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
python3-zstandard:
  debian: [python3-zstandard]
  fedora: [python3-zstandard]
  osx:
    pip:
      packages: [zstandard]
  ubuntu: [python3-zstandard]
python3-lz4:
  debian: [python3-lz4]
  fedora: [python3-lz4]
  osx:
    pip:
      packages: [lz4]
  ubuntu: [python3-lz4]
