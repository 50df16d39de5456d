<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asim_experiments</name>
  <version>0.1.0</version>
  <description>Experiments on the asim graph and on its controllers without ROS: the graph harness, the closed loop in one process, recovery criteria, push sweeps, recovery bounds, soak and benchmarks.</description>
  <maintainer email="asim@example.org">asim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>asim_msgs</exec_depend>
  <exec_depend>asim_ros</exec_depend>
  <exec_depend>asim_description</exec_depend>
  <exec_depend>asim_sim</exec_depend>
  <exec_depend>asim_interface</exec_depend>
  <exec_depend>asim_mpc</exec_depend>
  <exec_depend>asim_wbc</exec_depend>
  <exec_depend>asim_bag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-casadi-pip</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
