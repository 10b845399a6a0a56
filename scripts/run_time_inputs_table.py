"""The run-time input settings measured on the shipped weights: docs/results/diag/run_time_inputs.md from stgnit-eval files.

Each arm is one ``stgnit-eval`` of the shipped weights (every checkpoint, unchanged) with run-time settings of the
model written into copies of the checkpoints (``model.agent_speed_cap``, ``model.smooth_history`` and the smoother's
settings); the files are in ``docs/results/diag/run_time_inputs/``. Usage::

    .venv/bin/python scripts/run_time_inputs_table.py --out docs/results/diag/run_time_inputs.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stgnit_ros.learn.report_file import write_keeping_notes

FOLDER = Path("docs/results/diag/run_time_inputs")
#: file stem -> what the arm sets (in the order of the table)
ARMS = {
    "none": "none (the weights as trained)",
    "cap": "`agent_speed_cap` 0.5",
    "cap_fit": "cap + a line / quadratic fitted over the window (F test), every track",
    "cap_kalman_d3_a01": "cap + Kalman / RTS, jitter from third differences, dead band 0.015, `smooth_accel` 0.01",
    "cap_kalman_d3_a02": "cap + Kalman / RTS, jitter from third differences, dead band 0.015, `smooth_accel` 0.02",
    "cap_kalman_d3": "cap + Kalman / RTS, jitter from third differences, dead band 0.015, `smooth_accel` 0.03",
    "cap_kalman": "cap + Kalman / RTS, jitter from anti-correlated second differences, `smooth_accel` 0.03 (shipped)",
}
#: the arms also measured on the simulated test scenes (``sim_<stem>.json``: stgnit-eval --dataset sim, the default model)
SIM_ARMS = ("none", "cap", "cap_kalman_d3", "cap_kalman")
SCENES = ("eth", "hotel", "univ", "zara1", "zara2", "avg")
CONDITIONS = ("f", "p", "p-c", "p+jitter")


def rows(results: dict[str, dict]) -> list[str]:
    """Per arm and condition: minADE_3 per scene and the five-scene mean, ADE_1, and the mean's ratio to CVM-3 / LSCV-3."""
    out = ["| arm | condition | " + " | ".join(SCENES) + " | ADE_1 (avg) | x CVM-3 | x LSCV-3 | x CVM-3 on the smoothed history |",
           "|---|---|" + "---|" * (len(SCENES) + 4)]
    for stem, label in ARMS.items():
        models = results[stem]["models"]
        for cond in CONDITIONS:
            cells = models["stgnit"][cond]
            avg = cells["avg"]
            c3, l3 = models["cvm3"][cond]["avg"], models["lscv3"][cond]["avg"]
            smooth = models.get("cvm3_smooth", {}).get(cond, {}).get("avg")
            out.append(f"| {label} | `{cond}` | " + " | ".join(f"{cells[s]['ade']:.3f}" for s in SCENES)
                       + f" | {avg['ade1']:.3f} | {avg['ade'] / c3['ade']:.3f} | {avg['ade'] / l3['ade']:.3f} | "
                       + (f"{avg['ade'] / smooth['ade']:.3f} |" if smooth else "- |"))
    return out


def sim_rows(results: dict[str, dict]) -> list[str]:
    """Per arm: the default model's minADE_3 on the simulated test scenes and CVM-3's on the same (smoothed) histories."""
    out = ["| arm | " + " | ".join(f"`{c}`" for c in CONDITIONS[:3]) + " | CVM-3 on the smoothed history (`f`) |",
           "|---|" + "---|" * 4]
    for stem in SIM_ARMS:
        models = results[stem]["models"]
        smooth = models.get("cvm3_smooth", {}).get("f", {}).get("sim")
        out.append(f"| {ARMS[stem]} | " + " | ".join(f"{models['stgnit'][c]['sim']['ade']:.3f}" for c in CONDITIONS[:3])
                   + f" | {smooth['ade']:.3f} |" if smooth else f"| {ARMS[stem]} | " + " | ".join(
                       f"{models['stgnit'][c]['sim']['ade']:.3f}" for c in CONDITIONS[:3]) + " | - |")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--folder", type=Path, default=FOLDER)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    results = {stem: json.loads((args.folder / f"{stem}.json").read_text()) for stem in ARMS}
    sim = {stem: json.loads((args.folder / f"sim_{stem}.json").read_text()) for stem in SIM_ARMS}
    head = ["# Run-time inputs: the speed-capped agent frame and smoothed histories, on the trained weights", "",
            f"Source: `{args.folder}/*.json` (one `stgnit-eval` each, torch backend), `scripts/run_time_inputs_table.py`. "
            "minADE_3 in metres of the full pipeline (two passes, the stop layer on the scenes with a map), every "
            "checkpoint as shipped before 2026-12-25's second entry, only the named run-time settings changed "
            "(`config/train/default.yaml: run_time`). CVM-3 and LSCV-3 are the same in every arm; CVM-3 on the smoothed "
            "history (`cvm3_smooth`: the arm's smoother; reported since the smoother exists) is the baseline given the "
            "same pre-process.", ""]
    sim_head = ["", "The simulated test scenes (`stgnit-eval --dataset sim`, the default model; CVM-3 there: "
                f"{sim['none']['models']['cvm3']['f']['sim']['ade']:.3f} m in `f`):", ""]
    write_keeping_notes(args.out, head + rows(results) + sim_head + sim_rows(sim))


if __name__ == "__main__":
    main()
