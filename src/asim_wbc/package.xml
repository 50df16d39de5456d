<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asim_wbc</name>
  <version>0.1.0</version>
  <description>Whole-body controllers: feedback linearization of centroidal momentum (proposed) and a QP tracker (standard).</description>
  <maintainer email="asim@example.org">asim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>asim_msgs</exec_depend>
  <exec_depend>asim_description</exec_depend>
  <exec_depend>asim_ros</exec_depend>
  <exec_depend>asim_interface</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-daqp-pip</exec_depend>
  <exec_depend>python3-proxsuite-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
