<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cdlr_calibration</name>
  <version>0.1.0</version>
  <description>Calibration of the CDLR from its own sensors, ROS-free: the static-pose measurement model, the least-squares estimator with standard errors, identifiability and validation, simulated calibration data from the true robot of cdlr_sim, and the calibrate CLI that reads a recorded bag and writes a robot YAML.</description>
  <maintainer email="cdlr@example.org">CDLR team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>cdlr_model</exec_depend>
  <!-- the simulated calibration data (cdlr_calibration.simdata): the true robot, the controller that moves it -->
  <exec_depend>cdlr_sim</exec_depend>
  <exec_depend>cdlr_control</exec_depend>
  <!-- calibrate BAG: the project's MCAP reader, topic names and CDR codec -->
  <exec_depend>cdlr_bag</exec_depend>
  <exec_depend>cdlr_safety</exec_depend>
  <exec_depend>cdlr_experiments</exec_depend>
  <exec_depend>cdlr_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- pip: mcap (the rosbag2 metadata record of a single .mcap, bagdata.recorded_robot; no rosdep key, pinned in requirements.txt) -->
  <test_depend>cdlr_bringup</test_depend>  <!-- the session launcher writes the robot into a bag (test_robot_check) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
