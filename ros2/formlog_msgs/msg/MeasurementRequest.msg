# formlog.MeasurementRequest on /centre/measurement_request: the Centre asks the cameras
# to acquire the listed robots at an instant. header.stamp: acquire_at_ns.

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# Unique, increasing id of the request.
uint64 request_id
# Robots to measure (1-based ids, ascending).
uint32[] robot_ids
# When the cameras must acquire the image, ns from the run's origin.
uint64 acquire_at_ns
# The control update instant t_k this measurement is for, ns.
uint64 for_update_at_ns
