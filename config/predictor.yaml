# Parameters of the stgnit_predictor node; every value here is the default
# (ServiceConfig in stgnit_ros/core/service.py; test/test_node.py checks they agree).
#
#   ros2 run stgnit_ros predictor --ros-args --params-file config/predictor.yaml
#   stgnit-replay BAG --params-file config/predictor.yaml
#
# All parameters are read once at start-up (read-only).
/**/stgnit_predictor:
  ros__parameters:
    rate_hz: 2.5                # prediction rate; the period must be a whole number of 0.4 s steps (2.5, 1.25, 0.8333...)
    model_path: ""              # checkpoint; empty = the shipped weights stgnit_ros/weights/stgnit_all.pt
    device: "cpu"               # torch device (cpu, cuda)
    num_modes: 3                # modes published per track (at most the model's 3)
    obstacle_distance: 0.8      # m: occupied cells this close to a first-pass path become obstacle nodes
    max_obstacle_nodes: 48      # cap on obstacle nodes per prediction, nearest first
    use_obstacles: true         # second pass with obstacle nodes from the map
    use_clustering: true        # DBSCAN node order (as trained)
    occupied_threshold: 65      # OccupancyGrid cells >= this are obstacles; -1 (unknown) is free
    stale_timeout_s: 3.2        # tracks unseen this long are forgotten
    max_tracks: 500             # tracks held at most; beyond it the longest-unseen are forgotten
    track_namespaces: ["*"]     # marker namespaces that carry pedestrians; "*" = all
    torch_threads: 1            # torch CPU threads
    tick_delay_s: 0.1           # a tick predicts with the steps that ended this long before it (late detections still count)
    edge_radius: 4.0            # m: in crowded scenes, pairs farther apart than this at every step both are seen get no edge; 0 = none (docs/speed.md)
    obstacle_edge_radius: 2.0   # m: the same for pedestrian-obstacle pairs; 0 = as edge_radius
    edge_radius_min_tracks: 24  # the radii apply from this many tracks in the window on; smaller scenes stay fully connected
