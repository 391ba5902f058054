<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_mt_ga</name>
  <version>0.1.0</version>
  <description>Genetic algorithm of Chin and Chen (2007): the paper-exact GA engine, the online motion allocation (mu_x, mu_y) service and the offline loop-wise gain tuner with its action server and client.</description>
  <maintainer email="maintainers@hybrid-mt.dev">Hybrid MT maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run dependencies: what the package's modules import (test/test_package_deps.py checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>hybrid_mt_msgs</exec_depend>
  <exec_depend>hybrid_mt_control</exec_depend>
  <exec_depend>hybrid_mt_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- No rosdep key for these (none in rosdistro's rosdep/*.yaml), so rosdep cannot install them:
       pip install distributed (tune_campaign's dask cluster, campaign.py)
       pip install pygad (allocation_bench's comparison only; its test skips without it)
       requirements/ pins both for this workspace. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- scipy: the engine test's statistical reference. -->
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
