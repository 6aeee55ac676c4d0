# formlog.LinkCounts on /network/counts (field runs): the link's cumulative datagram counts.
# header.stamp: at_ns.

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# When the counts were taken, ns from the run's origin.
uint64 at_ns
# Datagrams read from the socket.
uint64 received
# Of those, admitted by the gate.
uint64 accepted
# Of those, refused by the gate.
uint64 refused
# Datagrams the kernel dropped (full socket buffer); empty where unknown.
uint64[<=1] kernel_dropped
# Per device of the scenario, cameras first.
DeviceCounts[] devices
