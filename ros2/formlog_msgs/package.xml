<?xml version="1.0"?>
<package format="3">
  <name>formlog_msgs</name>
  <version>0.2.0</version>
  <description>
    The message types of formlog's own topics (trigger decisions, measurement requests,
    Centre inputs, network events, refused inputs and datagrams), as `formlog export
    --format ros2` writes them into a rosbag2 bag. The definitions are exactly those the
    bag's schemas hold (docs/ROS2.md of the formlog repository).
  </description>
  <maintainer email="formlog@example.invalid">formlog</maintainer>
  <license>MIT OR Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
