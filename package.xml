<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>stgnit_ros</name>
  <version>0.1.0</version>
  <description>STGN-IT pedestrian trajectory prediction for mobile robots: predicts tracked pedestrians even when their histories have gaps (occlusions), with static obstacles from an OccupancyGrid.</description>
  <maintainer email="dev@stgnit-ros.invalid">stgnit_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below is listed with its source in test/data/rosdep_keys.yaml; test/unit/test_package_keys.py
       checks that the two agree. ROS packages of the Jazzy distribution (rosdep resolves them to ros-jazzy-*). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- The Python module tf2_ros comes from tf2_ros_py (tf2_ros is the C++ package). Without it the node runs with
       global_frame input only and says so: a warning at configure and WARN in /diagnostics. -->
  <exec_depend>tf2_ros_py</exec_depend>
  <!-- Optional: with bondpy the node forms Nav2's bond with its lifecycle manager (bond_heartbeat_period). -->
  <exec_depend>bondpy</exec_depend>
  <!-- The launch file: launch + launch_ros, and ros2launch for the `ros2 launch` command. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- rviz2 is not a dependency (a robot need not have a GUI): `ros2 launch ... rviz:=true` needs ros-jazzy-rviz2. -->

  <!-- Python (keys of rosdistro's rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>  <!-- stgnit-replay's figure, the training figures -->
  <exec_depend>python3-tqdm</exec_depend>        <!-- stgnit-train, stgnit-eval -->
  <!-- rosbags: the installed stgnit-replay and stgnit-convert read and write bags with it. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- The network runs on ONNX Runtime (backend onnxruntime, the default): a pip key; Ubuntu 24.04 refuses pip into
       the system Python (PEP 668), so the tested recipe (docs/node.md, "Bringup in a Nav2 robot") skips the pip keys
       and installs the pinned packages into a virtual environment that sees the system's ROS packages. -->
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <!-- torch: not needed by the node with backend onnxruntime; used by backend torch and by the installed stgnit-train,
       stgnit-eval and stgnit-bench. python3-torch is the system package (Ubuntu 24.04 ships an older torch than the
       2.13 CPU build of requirements-train.txt that the project is tested with; python3-pytorch-pip is an end-of-life
       key in rosdistro); the recipe skips it. -->
  <exec_depend>python3-torch</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- scikit-learn: only test/unit/test_ordering.py compares the DBSCAN ordering with it. -->
  <test_depend>python3-sklearn</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
