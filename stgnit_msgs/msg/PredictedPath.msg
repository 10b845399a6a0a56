# One predicted path (mode) of one person.
# path[j] is the predicted pose at header.stamp + (j + 1) * time_step of the enclosing PredictedPeople,
# in its header.frame_id (the node's global_frame). Orientation: the heading of the step (identity when it
# does not move).
geometry_msgs/Pose[] path
builtin_interfaces/Duration time_step
# Probability of this mode among the person's modes (1/K each when the model does not rank them; 1 for a fallback).
float32 probability
