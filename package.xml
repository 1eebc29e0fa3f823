<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>auv_bangbang</name>
  <version>0.1.0</version>
  <description>Time-optimal bang-bang guidance for AUVs by IPSO-SQP (improved particle swarm + SQP), with a depth-plane simulator, a surfacing planner and PID pitch programming.</description>
  <maintainer email="dev@auv-bangbang.invalid">auv_bangbang developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>  <!-- the demo's private ROS_DOMAIN_ID -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>auv_bangbang_interfaces</exec_depend>  <!-- the Surface action (in this repository) -->
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- numba (compiles the integrators; the PID tuner and the simulator need it) has no rosdep key for
       Ubuntu 24.04: install it with apt (python3-numba) or pip, see README.md -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
