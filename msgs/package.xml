<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haltere_msgs</name>
  <version>0.1.0</version>
  <description>
    Interfaces of the haltere nodes: campaniform afferent spikes
    (HaltereAfferents), the raw haltere deflection state (HaltereState), the
    behaviour's command beside its Twist (NavCommand), the controller's
    internals (ControlDebug), lockstep progress (LockstepProgress) and one
    decoded stroke cycle with its span (HaltereRateCycle). The Rust crate in
    the same directory mirrors them field for field.
  </description>
  <maintainer email="haltere@example.invalid">haltere developers</maintainer>
  <license>MIT OR Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
