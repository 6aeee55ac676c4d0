# formlog.CameraMeasurement: a pose measured by a camera. Only nested (in CentreInput):
# a bag carries each measurement as a geometry_msgs/PoseStamped on /camera_C/robot_N/pose.

# Camera that took the image (1-based).
uint32 camera_id
# Robot measured (1-based, R1..R3 as in the paper).
uint32 robot_id
# The request this measurement answers.
uint64 request_id
# When the image was acquired, ns from the run's origin.
uint64 acquired_at_ns
# Measured pose (metres, radians).
Pose2D pose
