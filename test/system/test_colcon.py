"""Packaging: colcon builds what ``ros2 run stgnit_ros predictor`` executes, with weights, RViz config and launch file;
the launch file declares its arguments; package.xml and LICENSE agree."""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def executable(install: Path) -> Path:
    """What ``ros2 run stgnit_ros predictor`` runs: ``<prefix>/lib/stgnit_ros/predictor``."""
    return install / "stgnit_ros" / "lib" / "stgnit_ros" / "predictor"


def sourced(install: Path, command: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run ``command`` in bash after sourcing the workspace (colcon-core's ``setup.sh``; a ROS install also has ``setup.bash``)."""
    return subprocess.run(
        ["bash", "-c", f". {install}/setup.sh && {command}"], cwd=install.parent, capture_output=True, text=True, timeout=timeout
    )


def test_colcon_build_installs_the_executable_and_the_ament_index(colcon_install: Path) -> None:
    exe = executable(colcon_install)
    assert exe.is_file() and os.access(exe, os.X_OK)
    assert (colcon_install / "stgnit_ros" / "share" / "ament_index" / "resource_index" / "packages" / "stgnit_ros").is_file()
    share = colcon_install / "stgnit_ros" / "share" / "stgnit_ros"
    for name in ("package.xml", "LICENSE", "config/predictor.yaml", "launch/predictor.launch.py", "rviz/stgnit.rviz"):
        assert (share / name).is_file(), name
    assert (share / "rviz" / "stgnit.rviz").read_bytes() == (REPO / "rviz" / "stgnit.rviz").read_bytes()
    imported = sourced(colcon_install, f"{sys.executable} -c 'import stgnit_ros; print(stgnit_ros.__file__)'")
    assert imported.returncode == 0, imported.stderr
    assert imported.stdout.strip().startswith(str(colcon_install)), imported.stdout  # the installed copy, not the source tree


def test_colcon_install_contains_the_weights(colcon_install: Path) -> None:
    """Every shipped checkpoint is installed, and the node's default model_path resolves inside the install."""
    code = "from stgnit_ros.weights import default_model_path as d; p = d(); print(p, p.is_file())"
    proc = sourced(colcon_install, f"{sys.executable} -c '{code}'")
    assert proc.returncode == 0, proc.stderr
    path, exists = proc.stdout.split()
    assert path.startswith(str(colcon_install)) and exists == "True", proc.stdout
    installed = {p.name: p for p in Path(path).parent.glob("*.pt")}
    shipped = sorted(p.name for p in (REPO / "stgnit_ros" / "weights").glob("*.pt"))
    assert sorted(installed) == shipped and "stgnit_all.pt" in shipped
    for name in shipped:
        assert installed[name].read_bytes() == (REPO / "stgnit_ros" / "weights" / name).read_bytes(), name


def shebang_interpreter(script: Path) -> list[str]:
    """The interpreter command of ``script``'s ``#!`` line (``/usr/bin/env python3`` is two words)."""
    first = script.read_text().splitlines()[0]
    assert first.startswith("#!"), first
    return first[2:].split()


def test_installed_entry_point_interpreter_imports_the_nodes_dependencies(colcon_install: Path) -> None:
    """What ``ros2 run stgnit_ros predictor`` executes is run by its shebang's interpreter: that interpreter, in the
    sourced workspace, must import the network runtime (onnxruntime), rclpy and the node. A plain ``colcon build`` from the system's
    colcon writes ``#!/usr/bin/python3``, which here (as on a robot whose pinned packages live in a venv) has none of
    them: the import fails, so this test catches that build."""
    interpreter = shebang_interpreter(executable(colcon_install))
    imports = ("import numpy, scipy, yaml, rclpy, lifecycle_msgs, onnxruntime, stgnit_ros.ros.node; "
               "print(onnxruntime.__version__)")
    proc = sourced(colcon_install, " ".join(interpreter) + f" -c '{imports}'")
    assert proc.returncode == 0, f"{interpreter} cannot import the node's dependencies:\n{proc.stderr[-2000:]}"
    assert proc.stdout.strip().split(".")[0].isdigit()  # a real onnxruntime, not a namespace package


def test_installed_executable_without_a_model_stays_up_unconfigured_and_says_why(colcon_install: Path, tmp_path: Path) -> None:
    """A missing model with autostart: the process does not exit; it logs why, stays unconfigured (a lifecycle manager
    sees it and /diagnostics reports ERROR), and exits 0 on SIGINT. Catches the old exit with status 1 that took the
    node out of a bringup."""
    import signal
    import time

    missing = tmp_path / "missing.pt"
    command = f". {colcon_install}/setup.sh && exec {executable(colcon_install)} --ros-args -p model_path:={missing}"
    proc = subprocess.Popen(["bash", "-c", command], cwd=colcon_install.parent, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(8.0)  # start-up of a fresh interpreter with torch; the node must still be running after it
        assert proc.poll() is None, proc.stdout.read()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert "does not exist" in out and str(missing) in out and "stays unconfigured" in out


LAUNCH = REPO / "launch" / "predictor.launch.py"
LAUNCH_ARGUMENTS = {"namespace", "params_file", "use_sim_time", "autostart", "log_level", "rviz",
                    "tracks", "map", "predicted_paths", "predicted_points"}


def launch_arguments_from_source() -> tuple[dict[str, str | None], set[str]]:
    """Without importing launch: ``({argument: default or None}, {names read with LaunchConfiguration})`` of the launch file."""
    tree = ast.parse(LAUNCH.read_text())
    assert "generate_launch_description" in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    (table,) = [n.value for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "ARGUMENTS"]
    declared = {name: default for name, default, _ in ast.literal_eval(table)}
    topics = next(n.value for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "TOPICS")
    used = {node.args[0].value for node in ast.walk(tree) if isinstance(node, ast.Call) and getattr(node.func, "id", "") ==
            "LaunchConfiguration" and isinstance(node.args[0], ast.Constant)}
    used |= set(ast.literal_eval(topics))  # LaunchConfiguration(topic) for each of TOPICS
    return declared, used


def test_launch_file_declares_its_arguments() -> None:
    declared, used = launch_arguments_from_source()
    assert LAUNCH_ARGUMENTS <= set(declared)
    assert used <= set(declared), f"LaunchConfiguration of undeclared arguments: {used - set(declared)}"
    assert declared["autostart"] == "true" and declared["use_sim_time"] == "false" and declared["rviz"] == "false"
    assert declared["namespace"] == "" and declared["log_level"] == "info"
    assert {declared[t] for t in ("tracks", "map", "predicted_paths", "predicted_points")} == {"tracks", "map", "predicted_paths",
                                                                                                "predicted_points"}
    if importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch / launch_ros are not installed here (no wheels): checked from the source only")
    from launch.actions import DeclareLaunchArgument

    spec = importlib.util.spec_from_file_location("predictor_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description().entities
    assert {e.name for e in entities if isinstance(e, DeclareLaunchArgument)} == set(declared)


def test_package_xml_and_licence() -> None:
    root = ET.parse(REPO / "package.xml").getroot()
    depends = {e.text for e in root.iter("exec_depend")}
    assert {"launch", "launch_ros", "rcl_interfaces", "builtin_interfaces", "lifecycle_msgs", "rclpy"} <= depends
    assert {"python3-torch", "tf2_ros_py", "ros2launch"} <= depends and "tf2_ros" not in depends  # test/unit/test_package_keys.py
    assert root.findtext("license") == "Apache-2.0"
    licence = (REPO / "LICENSE").read_text()
    assert "Apache License" in licence and "Version 2.0, January 2004" in licence and "END OF TERMS AND CONDITIONS" in licence
    assert 'license="Apache-2.0"' in (REPO / "setup.py").read_text()


def test_rviz_config_shows_tracks_paths_points_and_map() -> None:
    """rviz/stgnit.rviz (RViz2's YAML): fixed frame map; one display per topic, of the right class and QoS."""
    import yaml

    config = yaml.safe_load((REPO / "rviz" / "stgnit.rviz").read_text())["Visualization Manager"]
    assert config["Global Options"]["Fixed Frame"] == "map"
    displays = {d["Topic"]["Value"]: d for d in config["Displays"] if "Topic" in d}
    classes = {topic: d["Class"] for topic, d in displays.items()}
    assert classes == {"/map": "rviz_default_plugins/Map", "/tracks": "rviz_default_plugins/MarkerArray",
                       "/predicted_paths": "rviz_default_plugins/MarkerArray", "/predicted_points": "rviz_default_plugins/PointCloud2",
                       "/predicted_costmap": "rviz_default_plugins/Map"}
    assert all(d["Enabled"] for d in displays.values())
    assert displays["/map"]["Topic"]["Durability Policy"] == "Transient Local"  # map_server latches
    assert displays["/tracks"]["Topic"]["Reliability Policy"] == "Best Effort"  # connects to either kind of tracker
    assert displays["/predicted_points"]["Channel Name"] == "probability"
    assert {"stgnit/people/fallback", "stgnit/people/mode0"} <= set(displays["/predicted_paths"]["Namespaces"])
    # the launch file remaps exactly these absolute names into the node's namespace
    _, used = launch_arguments_from_source()
    assert {t.lstrip("/") for t in displays} <= used
