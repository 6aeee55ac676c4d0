# formlog.RejectedInput on /centre/rejected: an input the Centre refused. header.stamp: at_ns.

# Values of kind.
uint8 KIND_START=0
uint8 KIND_TICK=1
uint8 KIND_MEASUREMENT=2

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# When it was handed over, ns from the run's origin.
uint64 at_ns
# What kind of input it was (KIND_*).
uint8 kind
# Why it was refused, in words.
string reason
# True for a well-formed measurement the Centre did not believe (outside the arena, or beyond the innovation gate).
bool implausible
