<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_mt_control</name>
  <version>0.1.0</version>
  <description>Trajectory generator, CCPM controller and inverse-kinematics command splitter of the hybrid machine tool, with their ROS-free science: kinematics (Eq. 1-7, 13), trajectories, contour error and the CCPM control law (Eq. 18-23).</description>
  <maintainer email="maintainers@hybrid-mt.dev">Hybrid MT maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run dependencies: what the package's modules import (test/test_package_deps.py checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>hybrid_mt_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- python-control (plant_models.py, stability.py: the plants' discretisation and the loops'
       margins): rosdep's key installs it with pip. -->
  <exec_depend>python-control-pip</exec_depend>
  <!-- no rosdep key: pip install ruckig (the feed planner's jerk-limited time parametrisation,
       feed_planning.py; requirements/python.txt pins it). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
