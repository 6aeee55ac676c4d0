# formlog.CommandAck on /robot_N/ack (field runs): what became of one velocity command sent
# to a robot. header.stamp: sent_at_ns.

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# The robot (1-based).
uint32 robot_id
# The seq of the command's envelope: the key the robot's ack names.
uint64 command_seq
# True for a stop the Centre sent on its way out.
bool stop
# When the command left the Centre's socket, ns from the run's origin.
uint64 sent_at_ns
# When the Centre asked the robot to apply it, ns.
uint64 apply_at_ns
# When the robot received it, ns; empty when unacknowledged.
uint64[<=1] received_at_ns
# When the robot applied it, or will, ns; empty when unacknowledged.
uint64[<=1] applied_at_ns
# When the ack reached the Centre, ns; empty when unacknowledged.
uint64[<=1] acked_at_ns
