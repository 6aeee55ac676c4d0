# A planar pose in the arena frame (formlog.Pose2D).

# X position in the arena frame, metres.
float64 x
# Y position in the arena frame, metres.
float64 y
# Heading, radians, wrapped to (-pi, pi].
float64 theta
