# Every person the node predicts at one tick.
# header.stamp: the prediction time (t0); header.frame_id: the node's global_frame.
std_msgs/Header header
PredictedPerson[] people
