<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sdfric_ros</name>
  <version>0.1.0</version>
  <description>Digital (sampled, zero-order-hold) position control of a disk with viscous damping and
    Coulomb friction: exact stick-slip plant, P controller and envelope monitor as ROS 2 nodes, with the
    stability analysis of the paper as a library and the sdfric CLI.</description>
  <maintainer email="maintainers@sdfric.invalid">sdfric_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 Jazzy packages (checked against ros/rosdistro jazzy/distribution.yaml) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- rosdep keys (checked against ros/rosdistro rosdep/python.yaml); zstandard, for the default zstd
       compression of recorded bags, has no rosdep key: `sudo apt install python3-zstandard` (README) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
