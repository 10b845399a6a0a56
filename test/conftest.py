"""Shared fixtures: the real data root (skips when absent) and small synthetic scenes."""

from __future__ import annotations

import fcntl
import logging
import os
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import settings

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]


def shared_data_root() -> Path:
    return Path(os.environ.get("STGNIT_DATA_ROOT", REPO.parent / "shared" / "data"))


@pytest.fixture
def data_root() -> Path:
    root = shared_data_root()
    if not (root / "eth_ucy" / "all_data").exists():
        pytest.skip(f"ETH/UCY data not found under {root} (set STGNIT_DATA_ROOT or provide ../shared/data)")
    return root


class LogRecorder:
    """A service ``log`` callable that keeps ``(level, text)`` records for assertions."""

    def __init__(self) -> None:
        self.records: list[tuple[int, str]] = []

    def __call__(self, level: int, text: str) -> None:
        self.records.append((level, text))

    def warnings(self, needle: str = "") -> list[str]:
        return [t for lvl, t in self.records if lvl >= logging.WARNING and needle in t]

    def infos(self, needle: str = "") -> list[str]:
        return [t for lvl, t in self.records if lvl == logging.INFO and needle in t]


def walking_scene(n: int, seed: int = 0, gap_prob: float = 0.0, t_obs: int = 8, t_pred: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic straight-ish walkers: ``([t_obs, n, 2] history with NaN gaps, [t_pred, n, 2] future)``."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-5, 5, (n, 2))
    vel = rng.normal(0, 0.5, (n, 2))
    steps = np.arange(t_obs + t_pred)[:, None, None]
    track = start[None] + steps * vel[None] + rng.normal(0, 0.02, (t_obs + t_pred, n, 2))
    hist = track[:t_obs].copy()
    drop = rng.random((t_obs, n)) < gap_prob
    drop[-1] = False
    hist[drop] = np.nan
    return hist, track[t_obs:]


# --- ROS side (node, bags, colcon) ------------------------------------------------------------------------------------------------

# DDS: a domain of this run only, discovery on this machine only (set before any rclpy.init).
#: Domain ids the test runs of this host share out (0 is left to the user's own ROS graph; 101 is the last id whose
#: ports stay below the ephemeral range on Linux).
DOMAIN_IDS = range(1, 102)
_domain_lock = None  # the open, flock'ed file that reserves this run's id (released when the process exits)


def reserve_domain_id(lock_dir: Path | None = None) -> tuple[int, Any]:
    """A ROS domain id no other test run on this host holds: ids are tried in random order and each is reserved by an
    exclusive ``flock`` on ``<tmp>/stgnit_ros_domain_<id>.lock``, held while the returned file stays open (a crashed
    run frees its id: the kernel drops the lock with the process). Two concurrent runs cannot get the same id."""
    lock_dir = Path(tempfile.gettempdir()) if lock_dir is None else lock_dir
    ids = list(DOMAIN_IDS)
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        handle = open(lock_dir / f"stgnit_ros_domain_{domain}.lock", "a+")  # noqa: SIM115 - kept open on purpose
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        return domain, handle
    raise RuntimeError(f"every ROS domain id in {DOMAIN_IDS} is held by another test run on this host")


if "STGNIT_TEST_DOMAIN_ID" in os.environ:  # chosen by the caller (who then answers for clashes)
    os.environ["ROS_DOMAIN_ID"] = os.environ["STGNIT_TEST_DOMAIN_ID"]
else:
    _domain, _domain_lock = reserve_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(_domain)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


# --- hypothesis: derandomised in CI, a printed seed otherwise ------------------------------------------------------------------------

settings.register_profile("ci", derandomize=True, database=None, print_blob=True, deadline=None)
settings.register_profile("dev", print_blob=True, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))
#: The seed of this run's hypothesis tests outside CI (None in CI: derandomised); rerun with ``--hypothesis-seed``.
HYPOTHESIS_SEED: int | None = None


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: builds, DDS end-to-end, soaks, training, full replays (not in `make test-fast`)")
    global HYPOTHESIS_SEED
    if settings.get_current_profile_name() == "ci" or config.getoption("hypothesis_seed", None) is not None:
        return
    from hypothesis import core

    HYPOTHESIS_SEED = random.SystemRandom().randrange(2**32)
    core.global_force_seed = HYPOTHESIS_SEED  # what --hypothesis-seed sets


def pytest_report_header(config: pytest.Config) -> list[str]:
    seed = config.getoption("hypothesis_seed", None) or HYPOTHESIS_SEED
    how = "derandomised" if settings.get_current_profile_name() == "ci" else f"seed {seed} (rerun: --hypothesis-seed={seed})"
    return [f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}; hypothesis profile '{settings.get_current_profile_name()}': {how}"]


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    if HYPOTHESIS_SEED is not None and exitstatus != 0:
        terminalreporter.write_line(f"hypothesis seed of this run: {HYPOTHESIS_SEED} (rerun with --hypothesis-seed={HYPOTHESIS_SEED})")


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random-init STGN-IT with 8-wide layers (seed 0): for tests of the node, not of the model."""
    from stgnit_ros.config import ModelConfig, StgnitConfig
    from stgnit_ros.core.model import STGNIT
    from stgnit_ros.core.predictor import save_checkpoint

    cfg = ModelConfig(gru_hidden=8, bigru_hidden=8, mlp_hidden=8)
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("tiny") / "tiny.pt"
    save_checkpoint(path, STGNIT(cfg), StgnitConfig(model=cfg))
    return with_onnx(path)


@pytest.fixture(scope="session")
def small_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A randomly initialised STGN-IT checkpoint (seed 0) that ``TwoPassPredictor.load`` reads."""
    from stgnit_ros.config import ModelConfig, StgnitConfig
    from stgnit_ros.core.model import STGNIT
    from stgnit_ros.core.predictor import save_checkpoint

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "random.pt"
    save_checkpoint(path, STGNIT(ModelConfig()), StgnitConfig(), {"note": "random init for tests"})
    return with_onnx(path)


def with_onnx(checkpoint: Path) -> Path:
    """``checkpoint`` with its ONNX export beside it (``stgnit-export``), so the node's default backend runs it."""
    from stgnit_ros.learn.export import export_checkpoint

    export_checkpoint(checkpoint, verify=False)
    return checkpoint


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of this package in a temporary workspace; returns its ``install`` folder."""
    import shutil
    import subprocess
    import sys

    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "stgnit_ros"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in ("setup.py", "setup.cfg", "package.xml", "resource", "stgnit_ros", "config", "launch", "rviz", "LICENSE"):
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=ignore)
        else:
            src.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    # as docs/node.md's recipe builds: `python -m colcon build` with the environment's own Python, so the installed
    # entry point's shebang is that Python (test_colcon.py checks it can import the node's dependencies)
    proc = subprocess.run(
        [sys.executable, "-m", "colcon", "build", "--event-handlers", "console_direct-", "--base-paths", "src"],
        cwd=ws, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return ws / "install"


@pytest.fixture(scope="module")
def rclpy_context():
    """rclpy initialised once for a test module (``pytestmark = pytest.mark.usefixtures("rclpy_context")``)."""
    import rclpy

    rclpy.init()
    try:
        yield
    finally:
        rclpy.shutdown()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Everything under ``test/system`` is slow; a test elsewhere opts in with ``@pytest.mark.slow``."""
    system = REPO / "test" / "system"
    for item in items:
        if Path(str(item.fspath)).is_relative_to(system):
            item.add_marker(pytest.mark.slow)
