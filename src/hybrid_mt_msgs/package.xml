<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_mt_msgs</name>
  <version>0.1.0</version>
  <description>Messages, service and action of the hybrid serial-parallel machine tool stack
    (Chin and Chen 2007): task-space reference, motion command, axis command, controller state,
    motion allocation service and gain tuning action.</description>
  <maintainer email="maintainers@hybrid-mt.dev">Hybrid MT maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <!-- The field types' packages (std_msgs/Header, geometry_msgs/Vector3), and action_msgs, which
       rosidl_generate_interfaces requires of a package with an action. -->
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
