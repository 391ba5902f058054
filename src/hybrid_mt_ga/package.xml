<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_mt_ga</name>
  <version>0.1.0</version>
  <description>Genetic algorithm of Chin and Chen (2007): the paper-exact GA engine, the online motion allocation (mu_x, mu_y) service and the offline loop-wise gain tuner with its action server and client.</description>
  <maintainer email="maintainers@hybrid-mt.dev">Hybrid MT maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>hybrid_mt_msgs</exec_depend>
  <exec_depend>hybrid_mt_control</exec_depend>
  <exec_depend>hybrid_mt_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
