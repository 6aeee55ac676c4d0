# formlog.NetworkEvent on /network/events (simulation): one wireless message. header.stamp: sent_at_ns.

# Values of kind.
uint8 KIND_REQUEST=0
uint8 KIND_MEASUREMENT=1
uint8 KIND_COMMAND=2

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# What the message carried (KIND_*).
uint8 kind
# Unique id of the message in this run.
uint64 message_id
# Robot concerned (for a request: its first robot).
uint32 robot_id
# When it was sent, ns from the run's origin.
uint64 sent_at_ns
# When it was delivered, ns; empty when it was lost.
uint64[<=1] delivered_at_ns
