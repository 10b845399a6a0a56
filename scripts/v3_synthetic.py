"""The STGN-IT v3 synthetic cases, in-process, for any checkpoints (docs/results/diag/v3_screen.md).

Cases (0.4 s steps, 8 history + 12 future steps, no map):

- far walker: three people standing together, a fourth walks straight past at 1.2 m/s, 3 / 10 / 20 m from
  them (constant velocity is exact); the walker's minADE_3 and ADE_1;
- runner: one person alone on a straight line at 2.5 / 4 m/s; ADE_1;
- jitter: a straight walker at 1.2 m/s with 5 cm Gaussian noise on its history (100 draws); ADE_1 against
  LSCV's (a line through the last 4 steps) and a line through all 8;
- standing with jitter: a person standing still, 5 cm noise on the history (100 draws); ADE_1;
- circle: a walker on a 5 m circle at 1.2 m/s (8 phases); ADE_1 against constant velocity's.

    .venv/bin/python scripts/v3_synthetic.py stgnit_ros/weights/stgnit_all.pt runs/v3_screen/D_both_s0/best.pt
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.core.baselines import cvm, lscv
from stgnit_ros.core.motion import extrapolate, fit_motion
from stgnit_ros.core.predictor import TwoPassPredictor

T_OBS, T_PRED, STEP = 8, 12, 0.4


def line(start: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """``[20, 2]`` positions from ``start`` at ``velocity`` (m/s)."""
    return start + np.arange(T_OBS + T_PRED)[:, None] * STEP * np.asarray(velocity)


def cases(rng: np.random.Generator) -> dict[str, tuple[list[np.ndarray], list[np.ndarray], int]]:
    """``{case: (histories [8, N, 2], futures [12, N, 2], index of the person scored)}``."""
    out: dict[str, tuple[list[np.ndarray], list[np.ndarray], int]] = {}
    group = np.array([[0.0, 0.0], [0.6, 0.0], [0.3, 0.5]])
    for d in (3.0, 10.0, 20.0):
        walker = line(np.array([-4.8, d]), [1.2, 0.0])
        tracks = np.concatenate([np.repeat(group[None], 20, axis=0), walker[:, None]], axis=1)
        out[f"far walker {d:.0f} m"] = ([tracks[:T_OBS]], [tracks[T_OBS:]], 3)
    for v in (2.5, 4.0):
        track = line(np.array([2.0, -1.0]), v * np.array([np.cos(0.5), np.sin(0.5)]))[:, None]
        out[f"runner {v} m/s"] = ([track[:T_OBS]], [track[T_OBS:]], 0)
    hs, fs = [], []
    for _ in range(100):
        heading = rng.uniform(0, 2 * np.pi)
        track = line(rng.uniform(-3, 3, 2), 1.2 * np.array([np.cos(heading), np.sin(heading)]))[:, None]
        hs.append(track[:T_OBS] + rng.normal(0, 0.05, (T_OBS, 1, 2)))
        fs.append(track[T_OBS:])
    out["jitter 5 cm walker"] = (hs, fs, 0)
    hs, fs = [], []
    for _ in range(100):
        p = rng.uniform(-3, 3, 2)
        track = np.repeat(p[None, None], 20, axis=0)
        hs.append(track[:T_OBS] + rng.normal(0, 0.05, (T_OBS, 1, 2)))
        fs.append(track[T_OBS:])
    out["standing, 5 cm jitter"] = (hs, fs, 0)
    hs, fs = [], []
    omega = 1.2 * STEP / 5.0
    for phase in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        ang = phase + omega * np.arange(20)
        track = (5.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1))[:, None]
        hs.append(track[:T_OBS])
        fs.append(track[T_OBS:])
    out["circle 5 m"] = (hs, fs, 0)
    return out


def errors(paths: np.ndarray, future: np.ndarray, i: int) -> tuple[float, float]:
    """``(minADE_K, ADE_1)`` of person ``i`` (paths ``[K, T, N, 2]``, first mode = first published)."""
    err = np.linalg.norm(paths[:, :, i] - future[None, :, i], axis=-1).mean(axis=1)
    return float(err.min()), float(err[0])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = cases(np.random.default_rng(0))
    table: dict[str, dict[str, list[float]]] = {}
    for name, (hs, fs, i) in data.items():
        row = table.setdefault(name, {})
        for label, fn in (("cv", lambda h: cvm(h)), ("lscv", lambda h: lscv(h)),
                          ("line8", lambda h: extrapolate(fit_motion(h), T_PRED)[None])):
            row[label] = list(np.mean([errors(fn(h), f, i) for h, f in zip(hs, fs)], axis=0))
    for ckpt in args.checkpoints:
        pred = TwoPassPredictor.load(ckpt)
        for name, (hs, fs, i) in data.items():
            got = pred.predict_many(hs)
            table[name][str(ckpt)] = list(np.mean([errors(p.paths, f, i) for p, f in zip(got, fs)], axis=0))
    cols = ["cv", "lscv", "line8", *map(str, args.checkpoints)]
    print("| case | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for name, row in table.items():
        print(f"| {name} | " + " | ".join(f"{row[c][0]:.3f} / {row[c][1]:.3f}" for c in cols) + " |")
    if args.json:
        args.json.write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
