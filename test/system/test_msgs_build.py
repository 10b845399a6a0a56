"""``stgnit_msgs`` builds with colcon in a fresh workspace from the venv's wheels, and its messages cross DDS.

The steps are ``make msgs``'s (requirements-msgs.txt installed by ``make setup``): ``colcon build`` with the
venv's CMake configs on ``CMAKE_PREFIX_PATH`` / ``AMENT_PREFIX_PATH`` and ``-DPython3_EXECUTABLE`` the venv's
Python; the result is used from a separate process with only its ``site-packages`` on ``PYTHONPATH`` (nothing of
it on ``LD_LIBRARY_PATH``, no sourced setup file), as the node uses the venv build.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)

ROUND_TRIP = r"""
import sys, time
import numpy as np
import rclpy
from rclpy.node import Node
from stgnit_ros.ros.typed_output import load_types, predicted_people_message
from test.ros.test_messages import tick_result
import stgnit_msgs
assert stgnit_msgs.__file__.startswith(sys.argv[1]), stgnit_msgs.__file__  # the fresh build, not the venv's
types, problem = load_types()
assert types is not None, problem
rclpy.init()
node = Node("stgnit_msgs_round_trip")
got = []
node.create_subscription(types["PredictedPeople"], "people_round_trip", got.append, 10)
pub = node.create_publisher(types["PredictedPeople"], "people_round_trip", 10)
sent = predicted_people_message(tick_result(), types)
end = time.monotonic() + 20
while not got and time.monotonic() < end:
    pub.publish(sent)
    rclpy.spin_once(node, timeout_sec=0.1)
assert got, "nothing received"
msg = got[0]
assert [p.track_id for p in msg.people] == [p.track_id for p in sent.people] and len(msg.people[0].paths) == 3
xy = [[q.position.x, q.position.y] for q in msg.people[1].paths[2].path]
assert np.allclose(xy, [[q.position.x, q.position.y] for q in sent.people[1].paths[2].path])
print("round trip ok", len(msg.people))
"""


def test_colcon_builds_stgnit_msgs_from_the_wheels_and_it_crosses_dds(tmp_path: Path) -> None:
    """Catches: the interface package not building without a ROS install (the wheels' include paths, package.xml
    checks), a build that needs LD_LIBRARY_PATH or a sourced setup file, messages that do not serialize."""
    ws = tmp_path / "ws"
    shutil.copytree(REPO / "stgnit_msgs", ws / "src" / "stgnit_msgs")
    env = {**os.environ, "PATH": f"{VENV / 'bin'}:{os.environ.get('PATH', '')}", "CMAKE_PREFIX_PATH": str(VENV),
           "AMENT_PREFIX_PATH": str(VENV)}
    build = subprocess.run([sys.executable, "-m", "colcon", "--log-base", "log", "build", "--base-paths", "src",
                            "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}"],
                           cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, f"colcon build failed:\n{build.stdout[-3000:]}\n{build.stderr[-3000:]}"
    version = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    site = ws / "install" / "stgnit_msgs" / "lib" / version / "site-packages"
    assert (site / "stgnit_msgs" / "msg" / "_predicted_people.py").is_file()
    assert not list((ws / "install").rglob("CMakeCache.txt")) and str(ws) in str(site)
    clean = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH")}
    assert str(ws) not in clean.get("LD_LIBRARY_PATH", "")  # the venv's rclpy setting only, nothing of the build
    clean["PYTHONPATH"] = os.pathsep.join([str(site), str(REPO)])
    run = subprocess.run([sys.executable, "-c", ROUND_TRIP, str(site)], cwd=REPO, env=clean, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0 and "round trip ok" in run.stdout, f"{run.stdout[-2000:]}\n{run.stderr[-3000:]}"
