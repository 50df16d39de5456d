<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>asim_viz</name>
  <version>0.1.0</version>
  <description>Pictures of the balancer: Foxglove/RViz markers (CoM, CoP, support polygon, LIP and its plan, pushes), the markers node, and offscreen rendering of recorded runs.</description>
  <maintainer email="asim@example.org">asim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>asim_msgs</exec_depend>
  <exec_depend>asim_ros</exec_depend>
  <exec_depend>asim_description</exec_depend>
  <exec_depend>asim_interface</exec_depend>
  <exec_depend>asim_bag</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-av-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
