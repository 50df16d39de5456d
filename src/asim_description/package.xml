<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asim_description</name>
  <version>0.1.0</version>
  <description>The balancer robot: its MJCF model, the facts every package reads (joints, bodies, sole, masses) with loaders for MuJoCo and pinocchio, and its physical limits (config/robot.yaml).</description>
  <maintainer email="asim@example.org">asim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
