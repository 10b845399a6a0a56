"""The node's default backend (ONNX Runtime) runs without torch and predicts what the torch backend predicts.

The node's service (``PredictionService``, as the node and the bag replay build it) runs in a
subprocess where ``import torch`` fails; its ticks on a crowd with gaps and a map must equal those
of the torch backend in this process (1e-5 m). Breaks caught: a module on the runtime path that
imports torch (or scikit-learn, scipy, matplotlib), a backend that is not the one asked for, a
parameter that does not reach the predictor, an unclear error when a backend is missing.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.inference import BackendUnavailable
from stgnit_ros.core.service_config import ServiceConfig
from test.conftest import REPO

#: Runs ticks of a service on a synthetic crowd with a map and prints them as JSON. ``HEAVY`` are the modules
#: the runtime path must not load.
TICKS = textwrap.dedent('''
    import json, sys
    import numpy as np
    BLOCK = sys.argv[1] == "block"
    HEAVY = ("torch", "sklearn", "scipy", "matplotlib")
    if BLOCK:
        for name in HEAVY:
            sys.modules[name] = None  # importing it raises ImportError
    from stgnit_ros.core.obstacles import OccupancyMap
    from stgnit_ros.core.service import PredictionService, ServiceConfig, TrackUpdate
    config = ServiceConfig(backend=sys.argv[2], inference_threads=1)
    service = PredictionService.from_config(config, log=lambda *a: None)
    rng = np.random.default_rng(3)
    n, step, b0 = 40, 400_000_000, 1_000_000_000_000
    start = rng.uniform(-7, 7, (n, 2))
    vel = rng.normal(0, 0.4, (n, 2))
    occ = np.zeros((160, 160), dtype=bool)
    occ[:, 100:103] = True
    for r, c in rng.integers(0, 157, (50, 2)):
        occ[r:r + 3, c:c + 3] = True
    service.ingest_map(OccupancyMap(occ, 0.1, np.array([-8.0, -8.0]), "map"))
    out = []
    for j in range(12):
        stamp = b0 + j * step
        seen = rng.random(n) > 0.15
        pos = start + j * vel
        service.ingest_tracks(TrackUpdate.observations(np.flatnonzero(seen), pos[seen], stamp, "map"), stamp)
        if j >= 7:
            res = service.tick(stamp + round(config.tick_delay_s * 1e9))
            out.append({"ids": res.ids.tolist(), "paths": res.paths.tolist(), "prob": np.nan_to_num(res.probabilities).tolist()})
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in HEAVY and sys.modules[m] is not None)
    print(json.dumps({"backend": service.predictor.backend, "ticks": out, "heavy": loaded}))
''')


def _ticks(block: bool, backend: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", TICKS, "block" if block else "free", backend], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_onnx_backend_runs_without_torch_and_equals_the_torch_backend() -> None:
    free = _ticks(True, "onnxruntime")
    assert free["backend"] == "onnxruntime"
    assert free["heavy"] == []  # nothing of torch, scikit-learn, scipy or matplotlib was loaded
    ref = _ticks(False, "torch")
    assert ref["backend"] == "torch"
    assert len(free["ticks"]) == len(ref["ticks"]) == 5
    predicted = 0
    for a, b in zip(free["ticks"], ref["ticks"]):
        assert a["ids"] == b["ids"]
        np.testing.assert_allclose(np.array(a["paths"]), np.array(b["paths"]), atol=1e-5, rtol=0)
        np.testing.assert_allclose(np.array(a["prob"]), np.array(b["prob"]), atol=1e-5, rtol=0)
        predicted += len(a["ids"])
    assert predicted > 100


def test_a_backend_that_is_not_installed_says_so() -> None:
    code = textwrap.dedent('''
        import sys
        sys.modules["torch"] = None
        from stgnit_ros.core.service import PredictionService, ServiceConfig
        try:
            PredictionService.from_config(ServiceConfig(backend="torch"))
        except Exception as exc:
            print(type(exc).__name__, exc)
    ''')
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    said = proc.stdout
    assert "BackendUnavailable" in said and "not installed" in said and "onnxruntime" in said, said + proc.stderr


def test_backend_parameter_is_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="backend"):
        ServiceConfig(backend="tensorrt")
    from stgnit_ros.core.service import PredictionService

    bare = tmp_path / "bare.pt"
    bare.write_bytes((REPO / "stgnit_ros" / "weights" / "stgnit_all.pt").read_bytes())  # no exported files beside it
    with pytest.raises(BackendUnavailable, match="stgnit-export"):
        PredictionService.from_config(ServiceConfig(model_path=str(bare)))
