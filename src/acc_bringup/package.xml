<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acc_bringup</name>
  <version>0.1.0</version>
  <description>Application layer of the ACC stack: the acc command, running the graph (acc run, acc replay, the launch file), the in-process closed loop and the evaluation (acc cases, metrics, reports, plots).</description>
  <maintainer email="maintainers@acc-ensemble.invalid">ACC ensemble maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>acc_msgs_py</exec_depend>
  <exec_depend>acc_sim</exec_depend>
  <exec_depend>acc_perception</exec_depend>
  <exec_depend>acc_controller</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
