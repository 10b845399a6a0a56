# Every dependency key of package.xml, with where it resolves (checked by test/unit/test_package_keys.py).
# ros: a package of the Jazzy distribution (rosdistro jazzy/distribution.yaml; repository named).
# rosdep: a key of rosdistro's rosdep/python.yaml (system package or pip, as named).
# A key is added here only after checking it at its source.
exec_depend:
  rclpy: ros (ros2/rclpy)
  rcl_interfaces: ros (ros2/rcl_interfaces)
  builtin_interfaces: ros (ros2/rcl_interfaces)
  lifecycle_msgs: ros (ros2/rcl_interfaces)
  rosgraph_msgs: ros (ros2/rcl_interfaces)
  std_msgs: ros (ros2/common_interfaces)
  geometry_msgs: ros (ros2/common_interfaces)
  nav_msgs: ros (ros2/common_interfaces)
  sensor_msgs: ros (ros2/common_interfaces)
  visualization_msgs: ros (ros2/common_interfaces)
  diagnostic_msgs: ros (ros2/common_interfaces)
  tf2_ros_py: ros (ros2/geometry2; the Python module tf2_ros, the C++ package is tf2_ros)
  bondpy: ros (ros/bond_core)
  launch: ros (ros2/launch)
  launch_ros: ros (ros2/launch_ros)
  ros2launch: ros (ros2/launch_ros; the `ros2 launch` command)
  python3-numpy: rosdep python.yaml (debian/ubuntu python3-numpy)
  python3-scipy: rosdep python.yaml (ubuntu python3-scipy)
  python3-yaml: rosdep python.yaml (ubuntu python3-yaml)
  python3-matplotlib: rosdep python.yaml (ubuntu python3-matplotlib)
  python3-tqdm: rosdep python.yaml (ubuntu python3-tqdm)
  python3-rosbags-pip: rosdep python.yaml (pip rosbags; not in an older python.yaml snapshot, so rosdep older than it fails on it)
  python3-torch: rosdep python.yaml (ubuntu python3-torch; python3-pytorch-pip is an end-of-life migration alias)
  python3-onnxruntime-pip: rosdep python.yaml (pip onnxruntime)
test_depend:
  python3-pytest: rosdep python.yaml (ubuntu python3-pytest)
  python3-hypothesis: rosdep python.yaml (ubuntu python3-hypothesis)
  python3-sklearn: rosdep python.yaml (ubuntu python3-sklearn)
# Keys that must not be used (wrong or end-of-life), with the reason.
refused:
  tf2_ros: the C++ package; the Python module is in tf2_ros_py
  python3-pytorch-pip: end-of-life in rosdistro (migrate_eol_2025_04_30)
  python-pytorch-pip: end-of-life Python 2 key
# Third-party modules that the installed code imports, and the key that provides each. A module imported only inside
# `try: ... except ImportError` is optional and needs no key; `none:` names modules that need none, with the reason.
modules:
  rclpy: rclpy
  rcl_interfaces: rcl_interfaces
  builtin_interfaces: builtin_interfaces
  lifecycle_msgs: lifecycle_msgs
  rosgraph_msgs: rosgraph_msgs
  std_msgs: std_msgs
  geometry_msgs: geometry_msgs
  nav_msgs: nav_msgs
  sensor_msgs: sensor_msgs
  visualization_msgs: visualization_msgs
  diagnostic_msgs: diagnostic_msgs
  tf2_ros: tf2_ros_py
  bondpy: bondpy
  launch: launch
  launch_ros: launch_ros
  numpy: python3-numpy
  scipy: python3-scipy
  yaml: python3-yaml
  matplotlib: python3-matplotlib
  tqdm: python3-tqdm
  rosbags: python3-rosbags-pip
  torch: python3-torch
  onnxruntime: python3-onnxruntime-pip
none:
  lz4: installed with rosbags (its dependency), used to read lz4-compressed MCAP chunks
  backports: backports.zstd, installed with rosbags (its dependency), for zstd-compressed MCAP chunks
  PIL: Pillow, only for training on the ETH/UCY dataset's obstacle images (stgnit-train; requirements.txt)
  onnx: only stgnit-export (writing the ONNX graphs; requirements-train.txt); rosdep python.yaml has no onnx key
    (only python3-onnxruntime-pip and python3-onnxruntime-gpu-pip), so it is installed with pip where models are exported
  jupedsim: the crowd simulator for the bundled scenes only (requirements-sim.txt), not a node dependency
  shapely: installed with jupedsim (requirements-sim.txt), not a node dependency
