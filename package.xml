<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>panto_ros</name>
  <version>0.1.0</version>
  <description>Hardware-in-the-loop testing of the hydraulic damper of a high-speed railway
    pantograph: a four-bar framework, pan-head and catenary model (Nonlinear Dynamics,
    DOI 10.1007/s11071-019-04766-4) as ROS 2 nodes, with a CAN bridge to a damper bench.</description>
  <maintainer email="panto-ros@example.invalid">panto_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>sros2</exec_depend>
  <!-- cantools (bench protocol) and rosbags (recorder, analysis) come from PyPI:
       `pip install cantools rosbags` (README); no rosdep key was verified for them, and an
       unknown key would break `rosdep install`. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
