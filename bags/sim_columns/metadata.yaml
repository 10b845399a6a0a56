rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    stgnit.epoch_ns: '1700000000000000000'
    stgnit.occlusion: '{"drop_share": 0.0, "min_visible_share": 0.4, "n_rays": 5,
      "ped_radius": 0.25, "ray_step": null, "seed": 0, "sensor": {"fov_deg": 360.0,
      "range_m": 20.0, "x": 0.0, "y": 0.0, "yaw": 0.0, "yaw_deg": 0.0}}'
    stgnit.report: '{"counts": {"dropped_random": 0, "hidden_by_map": 259, "hidden_by_pedestrians":
      196, "hidden_out_of_fov": 0, "hidden_out_of_range": 0, "hidden_total": 420,
      "observations_gt": 1290, "observations_tracks": 870}, "grid": {"occupied_cells":
      53, "origin": [-0.578, -8.603], "resolution": 0.1, "shape": [172, 232]}, "hidden_share":
      0.3256, "histories": {"ground_truth_incomplete_share": 0.1774, "ground_truth_predicted":
      1122, "incomplete": 430, "incomplete_share": 0.6031, "predicted": 713}, "lidar_map":
      {"frames_missing_bin": 0, "frames_read": 225, "ground_z": -1.2, "occupied_cells":
      53}, "occlusion": {"drop_share": 0.0, "min_visible_share": 0.4, "n_rays": 5,
      "ped_radius": 0.25, "ray_step": null, "seed": 0, "sensor": {"fov_deg": 360.0,
      "range_m": 20.0, "x": 0.0, "y": 0.0, "yaw": 0.0, "yaw_deg": 0.0}}, "pedestrians":
      54, "sequence": 1, "simulation": {"area": [2.0, -6.0, 20.0, 6.0], "body_radius":
      0.2, "dt": 0.01, "duration_s": 90.0, "layout": "columns", "n_sitting": 1, "seed":
      1, "spawn_rate": 0.7, "speed_mean": 1.25, "speed_std": 0.2, "warmup_s": 15.0,
      "waypoint_share": 0.5}, "source": "simulate", "stcrowd": {"empty_frames": 0,
      "frames": 225, "ids_reappearing_after_gaps": 0, "observations": 1290, "pedestrians":
      54, "sitting_ids": 1, "sitting_items_left_out": 225, "track_gaps": 0}, "steps":
      225, "warnings": []}'
    stgnit.seed: '0'
    stgnit.simulation_seed: '1'
    stgnit.source: '{"sequence": 1, "simulation": {"area": [2.0, -6.0, 20.0, 6.0],
      "body_radius": 0.2, "dt": 0.01, "duration_s": 90.0, "layout": "columns", "n_sitting":
      1, "seed": 1, "spawn_rate": 0.7, "speed_mean": 1.25, "speed_std": 0.2, "warmup_s":
      15.0, "waypoint_share": 0.5}, "source": "simulate"}'
    stgnit.step_ns: '400000000'
  duration:
    nanoseconds: 89600000000
  files:
  - duration:
      nanoseconds: 89600000000
    message_count: 676
    path: sim_columns.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 676
  relative_file_paths:
  - sim_columns.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 225
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 1
    topic_metadata:
      name: /map
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/OccupancyGrid
      type_description_hash: 
        RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7
  - message_count: 225
    topic_metadata:
      name: /tracks
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: visualization_msgs/msg/MarkerArray
      type_description_hash: 
        RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
  - message_count: 225
    topic_metadata:
      name: /tracks_gt
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: visualization_msgs/msg/MarkerArray
      type_description_hash: 
        RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
  version: 9
