<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>plow_slip_ros</name>
  <version>0.1.0</version>
  <description>Quasi-static slip model of an asymmetric plowing unit (Troyanovskaya et al.,
    FME Transactions 49 (2021) 456): slip, curvature and path prediction and a steering
    feed-forward for ROS 2 Jazzy. The model is documented in docs/model.md.</description>
  <!-- Project contact and addresses: to be confirmed by the maintainers. -->
  <maintainer email="maintainers@plow-slip-ros.org">plow_slip_ros maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="website">https://github.com/plow-slip-ros/plow_slip_ros</url>
  <url type="repository">https://github.com/plow-slip-ros/plow_slip_ros</url>
  <url type="bugtracker">https://github.com/plow-slip-ros/plow_slip_ros/issues</url>

  <!-- Every third-party import of plow_slip_ros/ and launch/ (test/test_packaging.py checks
       this list against the code). Keys that the rosdistro lacks (the -pip ones, python3-zstandard,
       python3-lz4) are defined in rosdep/plow_slip_ros.yaml; every key is checked against a
       pinned copy of the rosdistro (test/data/rosdistro). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>

  <!-- Imports of test/ beyond the above. -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
