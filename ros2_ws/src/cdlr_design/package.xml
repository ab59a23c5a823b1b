<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>cdlr_design</name>
  <version>0.1.0</version>
  <description>Design optimisation, ROS-free: the hybrid waist robot (HWRR) cable Jacobian, condition number, global condition number and its PSO geometry optimisation (validation case), and the CDLR frame optimisation (pulley positions for a patient and task).</description>
  <maintainer email="cdlr@example.org">CDLR team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>cdlr_model</exec_depend>
  <exec_depend>cdlr_safety</exec_depend>
  <!-- the load of the prosthetic limb on the cuff: cdlr_sim.limb_load, for design cdlr with a limb -->
  <exec_depend>cdlr_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pyswarms (PSO) has no rosdep key: it comes from PyPI (requirements.txt pins pyswarms==1.3.0
       with attrs, tqdm, future; on an apt install of ROS: pip install pyswarms==1.3.0).
       pip: pyswarms -->
  <!-- `design compare-graph` runs cdlr_bringup's `graph` launcher as a subprocess and finds it
       through the ament index (ament_index_python); the rest of the package needs neither -->
  <exec_depend>cdlr_bringup</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- and reserves its ROS_DOMAIN_ID machine-wide with cdlr_bag.domains -->
  <exec_depend>cdlr_bag</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
