# formlog.ClockSample on /network/clock (field runs): one answered ping, the four instants of
# an NTP-style exchange. header.stamp: sent_ns.

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# The device's wire name ("camera_2", "robot_1").
string device
# The seq of the ping's envelope.
uint64 ping_seq
# T1: the ping left the Centre, ns from the run's origin.
uint64 sent_ns
# T2: the device received it, device clock, ns.
uint64 device_received_ns
# T3: the device sent the pong, device clock, ns.
uint64 device_sent_ns
# T4: the pong reached the Centre, ns.
uint64 received_ns
# (T4 - T1) - (T3 - T2): the time on the wire both ways, ns.
int64 round_trip_ns
# ((T2 - T1) + (T3 - T4)) / 2: the device's clock minus the Centre's, ns.
int64 offset_ns
