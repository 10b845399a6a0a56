# Parameters of the stgnit_predictor node; every value here is the default
# (ServiceConfig in stgnit_ros/core/service_config.py; test/unit/test_service.py checks they agree).
#
#   ros2 run stgnit_ros predictor --ros-args --params-file config/predictor.yaml
#   ros2 launch stgnit_ros predictor.launch.py params_file:=config/predictor.yaml
#   stgnit-replay BAG --params-file config/predictor.yaml
#
# [dynamic]: may change while the node runs (ros2 param set, validated; a rejected value says why).
# The others are read-only (read at configure): changing them needs a restart.
# autostart (true) is the node's own parameter: set it with the launch argument or -p autostart:=false; under a
# lifecycle manager set it false (keep this file out of Nav2's params file: Nav2's bringup rewrites every autostart key).
# bond_heartbeat_period (0.1 s, Nav2's name; 0 = no bond) likewise: the bond with a Nav2 lifecycle manager (docs/node.md).
/**/stgnit_predictor:
  ros__parameters:
    rate_hz: 2.5                # prediction rate; the period should be a whole number of 0.4 s steps (2.5, 1.25, 0.8333...)
    model_path: ""              # checkpoint; empty = the shipped weights stgnit_ros/weights/stgnit_all.pt
    backend: "onnxruntime"      # onnxruntime (the exported graphs beside the checkpoint, no torch) or torch (needs requirements-train.txt)
    device: "cpu"               # torch device (cpu, cuda)
    num_modes: 3                # [dynamic] modes published per track (at most the model's 3), mode 0 first (the single guess with the shipped weights)
    obstacle_distance: 0.8      # [dynamic] m: occupied cells this close to a first-pass path become obstacle nodes
    max_obstacle_nodes: 48      # [dynamic] cap on obstacle nodes per prediction, nearest first
    use_obstacles: true         # [dynamic] second pass with obstacle nodes from the map
    use_clustering: true        # [dynamic] DBSCAN node order (as trained)
    stop_at_obstacles: true     # [dynamic] end second-pass paths before the first occupied cell; false = the network's own paths
    smooth_history: true        # [dynamic] smooth each track's history before the network (its own jitter as noise; clean tracks unchanged)
    occupied_threshold: 65      # [dynamic] OccupancyGrid cells >= this are obstacles; -1 (unknown) is free
    stale_timeout_s: 3.2        # [dynamic] tracks unseen this long are forgotten
    max_tracks: 500             # tracks held at most; when full, new tracks replace unconfirmed ones, never established ones
    track_namespaces: ["*"]     # [dynamic] marker namespaces that carry pedestrians; "*" = all
    inference_threads: 1        # CPU threads of the network backend (the robot's cores are shared: docs/speed.md)
    tick_delay_s: 0.1           # [dynamic] a tick predicts with the steps that ended this long before it (late detections still count)
    edge_radius: 4.0            # [dynamic] m: in crowded scenes, pairs farther apart than this at every step both are seen get no edge; 0 = none (docs/speed.md)
    obstacle_edge_radius: 2.0   # [dynamic] m: the same for pedestrian-obstacle pairs; 0 = as edge_radius
    edge_radius_min_tracks: 0   # [dynamic] the radii apply from this many tracks in the window on (0 = always, as trained); smaller scenes are fully connected
    global_frame: "map"         # frame of the histories and of every output (REP-105 map or odom); other frames via tf2, else counted
    max_latency_s: 1.5          # [dynamic] s: tolerated lag of detection stamps behind the clock; older ones are counted (stamp_too_late)
    publish_fallback: true      # [dynamic] tracks the model does not predict get a flagged fallback (ns "fallback", cloud source 1/2)
    fallback_radius_m: 0.5      # [dynamic] m: radius of a stationary fallback (speed unknown)
    cloud_horizon_s: 1.2        # [dynamic] s: predicted_points holds the positions up to this far ahead (0.4 .. 4.8); an obstacle layer marks them all as obstacles now: near term only
    cloud_modes: "top1"         # [dynamic] predicted_points modes: all, top1 (mode 0: the single guess, or the most likely) or above (probability >= cloud_min_probability)
    cloud_min_probability: 0.0  # [dynamic] with cloud_modes above; each track's mode 0 is always kept
    cloud_inflation_m: 0.0      # [dynamic] m: > 0 adds a ring of 8 points at this radius around each point
    cloud_z_m: 0.5              # [dynamic] m: height of the cloud's points, inside the costmap's height band (Nav2's obstacle layer: 0.0 .. 2.0) and away from its bounds
    cost_grid_horizon_s: 2.4    # [dynamic] s: predicted_costmap (graded OccupancyGrid) holds the positions up to this far ahead
    cost_grid_decay_s: 1.2      # [dynamic] s: cost of a position t s ahead = cost_grid_max_value * mode probability * exp(-t / cost_grid_decay_s)
    cost_grid_radius_m: 0.3     # [dynamic] m: cells within this distance of a predicted position take its cost
    cost_grid_resolution_m: 0.1 # [dynamic] m: cell size of predicted_costmap
    cost_grid_size_m: 30.0      # [dynamic] m: predicted_costmap covers the predicted positions, at most this on a side
    cost_grid_max_value: 98     # [dynamic] value of a certain position now (at most 98: Nav2's StaticLayer reads 99 as inscribed, 100 as lethal)
    max_predicted_tracks: 200   # [dynamic] cap on tracks the model predicts per tick (established first); the rest get a fallback
    max_speed_mps: 10.0         # [dynamic] m/s: a detection implying a faster move is rejected (impossible_jump)
    scene_split_m: 50.0         # [dynamic] m: tracks this far from every other are predicted as a scene of their own; 0 = one scene
    history_sampling: interpolate  # [dynamic] 'interpolate': positions at the 0.4 s grid's instants (trackers at any rate); 'latest': the latest detection in each step
    history_tolerance_s: 0.2    # [dynamic] s: detections this near a grid instant give its position; none that near leaves a gap
