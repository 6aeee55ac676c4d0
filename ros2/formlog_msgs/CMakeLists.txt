cmake_minimum_required(VERSION 3.8)
project(formlog_msgs)

# formlog's own message types, as `formlog export --format ros2` writes them. The .msg files
# are generated from formlog's core/src/ros2/interfaces.rs (tests/ros2.rs checks they match).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CameraMeasurement.msg"
  "msg/CentreInput.msg"
  "msg/ClockSample.msg"
  "msg/CommandAck.msg"
  "msg/DeviceCounts.msg"
  "msg/LinkCounts.msg"
  "msg/MeasurementRequest.msg"
  "msg/NetworkEvent.msg"
  "msg/Pose2D.msg"
  "msg/RejectedDatagram.msg"
  "msg/RejectedInput.msg"
  "msg/TriggerDecision.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
