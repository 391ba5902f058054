<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_mt_bringup</name>
  <version>0.1.0</version>
  <description>Launch files, parameter YAML, graph runner, demo, benchmarks and reports of the hybrid machine tool stack.</description>
  <maintainer email="maintainers@hybrid-mt.dev">Hybrid MT maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run dependencies: what the package's modules import (test/test_package_deps.py checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>hybrid_mt_msgs</exec_depend>
  <exec_depend>hybrid_mt_control</exec_depend>
  <exec_depend>hybrid_mt_sim</exec_depend>
  <exec_depend>hybrid_mt_ga</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <!-- rosbags (recorder, report): rosdep's key installs it with pip. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- no rosdep key: pip install foxglove-sdk (live_view's WebSocket server and bag_view's MCAP,
       foxglove_view.py) -->
  <!-- launch/hybrid_mt.launch.yaml under `ros2 launch`: the YAML front end and the Node action. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_yaml</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- scripts/run_graph.sh starts the nodes with `ros2 run`. -->
  <exec_depend>ros2run</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
