<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acc_sim</name>
  <version>0.1.0</version>
  <description>Longitudinal car-following simulator: plant, lead profiles, stereo rendering, scenarios, dataset generation, sim_node and replay_node.</description>
  <maintainer email="maintainers@acc-ensemble.invalid">ACC ensemble maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>acc_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
