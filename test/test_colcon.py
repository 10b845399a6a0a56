"""Packaging: colcon builds what ``ros2 run stgnit_ros predictor`` executes; the launch file parses."""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
    for name in ("package.xml", "config/predictor.yaml", "launch/predictor.launch.py"):
        assert (share / name).is_file(), name
    imported = sourced(colcon_install, f"{sys.executable} -c 'import stgnit_ros; print(stgnit_ros.__file__)'")
    assert imported.returncode == 0, imported.stderr
    assert imported.stdout.strip().startswith(str(colcon_install)), imported.stdout  # the installed copy, not the source tree


def test_installed_executable_starts_and_fails_clearly_without_a_model(colcon_install: Path, tmp_path: Path) -> None:
    missing = tmp_path / "missing.pt"
    proc = sourced(colcon_install, f"{executable(colcon_install)} --ros-args -p model_path:={missing}")
    assert proc.returncode == 1
    assert "does not exist" in proc.stdout + proc.stderr and str(missing) in proc.stdout + proc.stderr


def test_launch_file_parses() -> None:
    path = REPO / "launch" / "predictor.launch.py"
    tree = ast.parse(path.read_text())
    assert "generate_launch_description" in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    if importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch / launch_ros are not installed here (no wheels): only parse-checked")
    spec = importlib.util.spec_from_file_location("predictor_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.generate_launch_description().entities
