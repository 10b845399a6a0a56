# The predicted future of one tracked person.

# Output id: unique among the tracks the node holds and never given to another person while an earlier
# prediction with it may still be in use (the same id as the predicted_points field track_id).
uint32 track_id
# The track's identity at the source: the tracker's marker namespace and id.
string source_namespace
int32 source_id

# How the paths were made.
uint8 SOURCE_MODEL = 0
uint8 SOURCE_FALLBACK_CV = 1
uint8 SOURCE_FALLBACK_STATIONARY = 2
uint8 source
# A stationary fallback's radius (m) around its position; 0 otherwise.
float32 radius

# The modes, most likely (or the model's single guess) first; one path for a fallback.
PredictedPath[] paths
