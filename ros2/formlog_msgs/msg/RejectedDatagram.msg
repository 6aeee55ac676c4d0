# formlog.RejectedDatagram on /network/rejected (field runs): a datagram refused before it
# could reach the Centre. header.stamp: at_ns.

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# When it arrived, ns on the Centre's clock from the run's origin.
uint64 at_ns
# The address it came from ("ip:port").
string sender
# Why: oversized, malformed, version, unknown_sender, session, replayed, ...
string reason
# What exactly was wrong, in words.
string detail
# Its first bytes (at most 64), hex.
string first_bytes
# Its length, bytes.
uint64 length
