# formlog.TriggerDecision on /centre/trigger: one control update and the predicted next
# one, with what it was computed from. header.stamp: t_ns.

# Values of reason and next_reason.
uint8 REASON_INITIAL=0
uint8 REASON_LYAPUNOV=1
uint8 REASON_T_MAX=2
uint8 REASON_PERIODIC=3
uint8 REASON_REMEASURE=4

# header.stamp: the instant the message is about (see each type); frame_id is empty.
std_msgs/Header header
# "periodic", "centralized" or "decentralized".
string strategy
# Robots updated by this decision (1-based, ascending).
uint32[] robot_ids
# The update instant t_k, ns from the run's origin.
uint64 t_ns
# The predicted next update instant t_k+1, ns.
uint64 next_t_ns
# Why this update happened (REASON_*).
uint8 reason
# Why the next update is scheduled when it is (REASON_*).
uint8 next_reason
# Lyapunov threshold of the trigger: V0 or V0/N; dimensionless.
float64 threshold
# Lyapunov function at t_k on the estimate: V (10) or V_n (9).
float64 lyapunov
# Predicted Lyapunov function at t_k+1.
float64 predicted_next_lyapunov
# True when a fresh measurement of every robot of this update arrived in time.
bool measured
