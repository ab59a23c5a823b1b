<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cdlr_sim</name>
  <version>0.1.0</version>
  <description>Robot model of the cable-driven lower-limb rehabilitation robot: configuration, kinematics, statics, stiffness, plant dynamics, sensor models, reference trajectories, simulated patient and the graph launcher.</description>
  <maintainer email="cdlr@example.org">CDLR team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
