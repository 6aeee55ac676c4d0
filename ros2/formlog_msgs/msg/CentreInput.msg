# formlog.CentreInput on /centre/input: one input of the Centre, in the order it processed
# them. header.stamp: at_ns.

# Values of kind.
uint8 KIND_START=0
uint8 KIND_TICK=1
uint8 KIND_MEASUREMENT=2

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# Position in the order the Centre processed its inputs, from 1 without gaps.
uint64 seq
# Centre-clock time the input was handed over, ns from the run's origin.
uint64 at_ns
# Start, tick or measurement (KIND_*).
uint8 kind
# For a tick: how late it was handed over, ns; empty otherwise.
uint64[<=1] late_ns
# For a measurement: the measurement; empty otherwise.
CameraMeasurement[<=1] measurement
