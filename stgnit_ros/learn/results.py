"""The evaluation's report: ``results.json`` from the scenes' tallies, the goals it allows to check, the Markdown."""

from __future__ import annotations

from typing import Any

import numpy as np

from stgnit_ros.data.eth_ucy import CONDITIONS, SCENES
from stgnit_ros.learn.evaluation import (
    ABLATION_CONDITIONS,
    BASELINES,
    EVAL_CONDITIONS,
    JITTER_CONDITION,
    JITTER_SIGMA,
    MODELS,
    SCENE_ORDER,
    SIM_SCENE,
    SceneTally,
)

LABELS = {
    "stgnit": "STGN-IT",
    "cvm": "CVM",
    "cvm3": "CVM-3",
    "cvm3_stop": "CVM-3 through the stop layer",
    "lscv": "LSCV (least-squares line, last 4 steps)",
    "lscv3": "LSCV-3",
    "cvm_smooth": "CVM on the smoothed history",
    "cvm3_smooth": "CVM-3 on the smoothed history",
    "stgnit_wo_obs": "STGN-IT w/o obstacle nodes",
    "stgnit_wo_obs_stop": "STGN-IT w/o obstacle nodes, through the stop layer",
    "stgnit_wo_code": "STGN-IT w/o observation codes",
    "stgnit_wo_clu": "STGN-IT w/o clustering",
    "stgnit_no_stop": "STGN-IT without the stop layer (learned steering only)",
}


def _fmt(cell: dict[str, Any] | None) -> str:
    if not cell or cell.get("n", 0) == 0:
        return "n/a"
    return f"{cell['ade']:.2f}/{cell['fde']:.2f} ({cell['n']})"


def _fmt_k1(cell: dict[str, Any] | None) -> str:
    if not cell or "ade1" not in cell:
        return "n/a"
    return f"{cell['ade1']:.2f}/{cell['fde1']:.2f} ({cell['n']})"


def build_results(tallies: dict[str, SceneTally]) -> dict[str, Any]:
    """The ``results.json`` structure, with scene ``avg`` = plain mean of five scenes."""
    res: dict[str, Any] = {"models": {}, "inside_obstacles": {}, "incomplete": {}}
    for model in MODELS:
        for cond in EVAL_CONDITIONS:
            per: dict[str, Any] = {}
            for scene, t in tallies.items():
                tl = t.errors.get(model, {}).get(cond)
                if tl is not None and tl.n:
                    per[scene] = {"ade": tl.ade, "fde": tl.fde, "n": tl.n}
                    t1 = t.k1.get(model, {}).get(cond)
                    if t1 is not None and t1.n:
                        per[scene].update(ade1=t1.ade, fde1=t1.fde)
                    if model == "stgnit":
                        res["incomplete"].setdefault(cond, {})[scene] = tl.n_incomplete
            if per and all(s in per for s in SCENES) and len(tallies) == len(SCENES):
                keys = [key for key in ("ade", "fde", "ade1", "fde1") if all(key in per[s] for s in SCENES)]
                per["avg"] = {key: float(np.mean([per[s][key] for s in SCENES])) for key in keys}
                per["avg"]["n"] = int(sum(per[s]["n"] for s in SCENES))
            if per:
                res["models"].setdefault(model, {})[cond] = per
    res["reliability"] = reliability_table(tallies)
    for scene, t in tallies.items():
        for model, conds in t.inside.items():
            for cond, (hits, total) in conds.items():
                if total:
                    res["inside_obstacles"].setdefault(scene, {}).setdefault(model, {})[cond] = hits / total
    return res


#: Bin edges of the reliability table (probability of the top-ranked mode).
RELIABILITY_BINS = (0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0001)


def reliability_table(tallies: dict[str, SceneTally]) -> dict[str, dict[str, list[dict[str, float]]]]:
    """Per model and condition (scenes pooled): for each bin of the top mode's predicted probability,
    ``{"lo", "hi", "n", "mean_probability", "top_is_best"}`` (how often the top mode is the best of K)."""
    out: dict[str, dict[str, list[dict[str, float]]]] = {}
    keys = sorted({k for t in tallies.values() for k in t.reliability})
    for model, cond in keys:
        pairs = np.concatenate([a for t in tallies.values() for a in t.reliability.get((model, cond), [])])
        rows = []
        for lo, hi in zip(RELIABILITY_BINS[:-1], RELIABILITY_BINS[1:]):
            inb = (pairs[:, 0] >= lo) & (pairs[:, 0] < hi)
            if inb.any():
                rows.append({"lo": lo, "hi": min(hi, 1.0), "n": int(inb.sum()), "mean_probability": float(pairs[inb, 0].mean()),
                             "top_is_best": float(pairs[inb, 1].mean())})
        out.setdefault(model, {})[cond] = rows
    return out


#: Goals of STGN-IT v2: five-scene averages against baselines of the same run.
CVM3_RATIO_GOAL = 0.80  # minADE_3 and minFDE_3 <= this x CVM-3's, in f, p and p-c
PC_OVER_F_GOAL = 1.10  # p-c minADE_3 <= this x f's
TOP1_OVER_CV_GOAL = 0.95  # ADE_1 and FDE_1 of the top-ranked mode <= this x constant velocity's
INSIDE_MARGIN = 0.005  # hotel: share of predicted points in occupied cells <= ground truth + 0.5 pp
ABLATION_WORSE_GOAL = 1.03  # each ablation >= 3 % worse than the full model on p (hotel, univ)
SIM_INSIDE_GOAL = 0.001  # simulated test scenes: <= 0.1 % of predicted points in occupied cells
SIM_CVM3_GOAL = 0.85  # simulated test scenes: minADE_3 <= this x CVM-3's


JITTER_LSCV3_GOAL = 0.85  # p+jitter: minADE_3 <= this x LSCV-3's
JITTER_LSCV_GOAL = 0.92  # p+jitter: ADE_1 <= this x LSCV's
CVM3_STOP_GOAL = 0.80  # eth, hotel p: the full pipeline's minADE_3 <= this x CVM-3 through the same stop layer


def goal_rows(res: dict[str, Any]) -> list[tuple[str, str, bool]]:
    """``(goal, measured, met)`` for every goal that the results allow to check."""
    rows: list[tuple[str, str, bool]] = []
    models = res["models"]

    def cell(model: str, cond: str, scene: str = "avg") -> dict[str, Any] | None:
        return models.get(model, {}).get(cond, {}).get(scene)

    for cond in CONDITIONS:
        a, c3, cv = cell("stgnit", cond), cell("cvm3", cond), cell("cvm", cond)
        if a and c3:
            ra, rf = a["ade"] / c3["ade"], a["fde"] / c3["fde"]
            rows.append((f"`{cond}` minADE_3 and minFDE_3 <= {CVM3_RATIO_GOAL:.2f} x CVM-3", f"{ra:.3f} x / {rf:.3f} x",
                         ra <= CVM3_RATIO_GOAL and rf <= CVM3_RATIO_GOAL))
        if a and cv and "ade1" in a and "ade1" in cv:
            ra, rf = a["ade1"] / cv["ade1"], a["fde1"] / cv["fde1"]
            rows.append((f"`{cond}` top mode ADE_1 and FDE_1 <= {TOP1_OVER_CV_GOAL:.2f} x CVM", f"{ra:.3f} x / {rf:.3f} x",
                         ra <= TOP1_OVER_CV_GOAL and rf <= TOP1_OVER_CV_GOAL))
    a, l3, l1 = cell("stgnit_no_stop" if cell("stgnit_no_stop", JITTER_CONDITION) else "stgnit", JITTER_CONDITION), \
        cell("lscv3", JITTER_CONDITION), cell("lscv", JITTER_CONDITION)
    if a and l3 and l1 and "ade1" in a:
        ra, r1 = a["ade"] / l3["ade"], a["ade1"] / l1["ade1"]
        rows.append((f"`{JITTER_CONDITION}` minADE_3 <= {JITTER_LSCV3_GOAL:.2f} x LSCV-3 and ADE_1 <= {JITTER_LSCV_GOAL:.2f} x LSCV",
                     f"{ra:.3f} x / {r1:.3f} x", ra <= JITTER_LSCV3_GOAL and r1 <= JITTER_LSCV_GOAL))
    for scene in ("eth", "hotel"):
        full, stop = cell("stgnit", "p", scene), cell("cvm3_stop", "p", scene)
        if full and stop:
            r = full["ade"] / stop["ade"]
            rows.append((f"{scene} `p`: full pipeline minADE_3 <= {CVM3_STOP_GOAL:.2f} x CVM-3 through the stop layer", f"{r:.3f} x",
                         r <= CVM3_STOP_GOAL))
    f, pc = cell("stgnit", "f"), cell("stgnit", "p-c")
    if f and pc:
        r = pc["ade"] / f["ade"]
        rows.append((f"`p-c` minADE_3 <= {PC_OVER_F_GOAL:.2f} x `f`", f"{r:.3f} x", r <= PC_OVER_F_GOAL))
    inside = res["inside_obstacles"].get("hotel", {})
    for cond in CONDITIONS:
        gt, full, wo = (inside.get(m, {}).get(cond) for m in ("ground_truth", "stgnit", "stgnit_wo_obs"))
        if gt is not None and full is not None:
            rows.append((f"hotel `{cond}`: in obstacles <= ground truth + 0.5 pp", f"{100 * full:.2f} % vs {100 * gt:.2f} %",
                         full <= gt + INSIDE_MARGIN))
        learned = inside.get("stgnit_no_stop", {}).get(cond)
        if gt is not None and learned is not None:
            rows.append((f"hotel `{cond}`, learned only (no stop layer): in obstacles <= ground truth + 0.5 pp",
                         f"{100 * learned:.2f} % vs {100 * gt:.2f} %", learned <= gt + INSIDE_MARGIN))
        if full is not None and wo is not None:
            rows.append((f"hotel `{cond}`: in obstacles < without obstacle nodes", f"{100 * full:.2f} % vs {100 * wo:.2f} %", full < wo))
    sim_inside = res["inside_obstacles"].get(SIM_SCENE, {})
    for cond in CONDITIONS:
        for key, label in (("stgnit", ""), ("stgnit_no_stop", ", learned only (no stop layer)")):
            full = sim_inside.get(key, {}).get(cond)
            if full is not None:
                rows.append((f"sim `{cond}`{label}: in obstacles <= {100 * SIM_INSIDE_GOAL:.1f} %", f"{100 * full:.2f} %",
                             full <= SIM_INSIDE_GOAL))
        a, c3 = cell("stgnit", cond, SIM_SCENE), cell("cvm3", cond, SIM_SCENE)
        if a and c3:
            r = a["ade"] / c3["ade"]
            rows.append((f"sim `{cond}`: minADE_3 <= {SIM_CVM3_GOAL:.2f} x CVM-3", f"{r:.3f} x", r <= SIM_CVM3_GOAL))
    # the obstacle nodes with the stop layer on in both arms: the full model against its first pass through the same layer
    pairs = [(cell("stgnit", "p", sc), cell("stgnit_wo_obs_stop", "p", sc)) for sc in ("eth", "hotel")]
    if all(full and wo for full, wo in pairs):
        full_m, wo_m = (sum(p[k]["ade"] for p in pairs) / len(pairs) for k in (0, 1))
        r = wo_m / full_m
        rows.append((f"stop layer in both arms: {LABELS['stgnit_wo_obs']} >= 3 % worse than full on `p` (eth + hotel mean)",
                     f"{wo_m:.3f} vs {full_m:.3f} ADE ({100 * (r - 1):+.1f} %)", r >= ABLATION_WORSE_GOAL))
    for model in ("stgnit_wo_obs", "stgnit_wo_code", "stgnit_wo_clu"):
        for scene, abl in models.get(model, {}).get("p", {}).items():
            full = cell("stgnit", "p", scene)
            if model == "stgnit_wo_obs" and scene not in res["inside_obstacles"]:
                continue  # no map: no obstacle nodes, the two are the same model
            if full and scene != "avg":
                r = abl["ade"] / full["ade"]
                rows.append((f"{LABELS[model]} >= 3 % worse than full on `p` ({scene})",
                             f"{abl['ade']:.3f} vs {full['ade']:.3f} ADE ({100 * (r - 1):+.1f} %)", r >= ABLATION_WORSE_GOAL))
    return rows


def render_markdown(res: dict[str, Any], meta: dict[str, Any]) -> str:
    """Markdown tables: Table 1, ablations, obstacle shares, goals."""
    scenes = [s for s in [*SCENE_ORDER, "avg"] if any(s in res["models"].get(m, {}).get(c, {}) for m in MODELS for c in CONDITIONS)]
    lines = ["# STGN-IT on ETH/UCY (leave-one-scene-out)", ""]
    lines.append(
        "minADE_3/minFDE_3 in metres (pedestrians scored); avg = plain mean of the five scenes. "
        "Conditions per `docs/conditions.md`: `f` complete histories, `p` observed at t0 and 3+ of 8 steps, "
        "`p-c` as `p` after the hash removal of 10 % of observations. One STGN-IT model per test scene, "
        "trained in pad mode, serves all three conditions."
    )
    header = ["| scene | model | " + " | ".join(EVAL_CONDITIONS) + " |", "|---|---|" + "---|" * len(EVAL_CONDITIONS)]
    lines += ["", "## Table 1", "", f"`{JITTER_CONDITION}`: the `p` windows with Gaussian noise of {100 * JITTER_SIGMA:.0f} cm on every "
              "observed history position (seeded by the window; futures untouched). Baselines: CVM-3 through the stop layer "
              "(`cvm3_stop`, scenes with a map; CVM-3 elsewhere), LSCV: a least-squares line through the last 4 observed "
              "steps from its fitted t0 position, LSCV-3 its fan with CVM-3's angle.", "", *header]
    for scene in scenes:
        for model in ("stgnit", "stgnit_no_stop", *BASELINES):
            cells = [_fmt(res["models"].get(model, {}).get(c, {}).get(scene)) for c in EVAL_CONDITIONS]
            if model == "stgnit_no_stop" and all(c == "n/a" for c in cells):
                continue
            lines.append(f"| {scene} | {LABELS[model]} | " + " | ".join(cells) + " |")
    inc = res.get("incomplete", {})
    if inc:
        lines += ["", "Scored pedestrians with an incomplete history (STGN-IT rows):", ""]
        present = [s for s in SCENE_ORDER if any(s in inc.get(c, {}) for c in CONDITIONS)]
        lines += ["| condition | " + " | ".join(present) + " |"]
        lines += ["|---|" + "---|" * len(present)]
        for c in CONDITIONS:
            lines.append(f"| {c} | " + " | ".join(str(inc.get(c, {}).get(s, "n/a")) for s in present) + " |")
    lines += [
        "",
        "## Top-ranked mode (ADE_1/FDE_1)",
        "",
        "K = 1: STGN-IT's first published path (the single guess, `guess_mode`, with the shipped weights; "
        "for a model without one the most likely mode), CVM's path, CVM-3's first path (= CVM).",
        "",
        *header,
    ]
    for scene in scenes:
        for model in ("stgnit", "cvm", "lscv"):
            cells = [_fmt_k1(res["models"].get(model, {}).get(c, {}).get(scene)) for c in EVAL_CONDITIONS]
            lines.append(f"| {scene} | {LABELS[model]} K=1 | " + " | ".join(cells) + " |")
    rel = res.get("reliability", {}).get("stgnit", {})
    if rel:
        lines += ["", "## Reliability of the top mode (scenes pooled)", "",
                  "Mean predicted probability of the first published path (the top-ranked mode) against how often it is "
                  "the best of the K modes.", "",
                  "| condition | probability bin | n | mean probability | top mode is best |", "|---|---|---|---|---|"]
        for c in CONDITIONS:
            for r in rel.get(c, []):
                lines.append(f"| {c} | [{r['lo']:.1f}, {r['hi']:.1f}) | {r['n']} | {r['mean_probability']:.3f} | {r['top_is_best']:.3f} |")
    lines += ["", "## Ablations (minADE_3/minFDE_3)", "", "| scene | model | f | p |", "|---|---|---|---|"]
    for scene in scenes:
        for model in ("stgnit", "stgnit_no_stop", "stgnit_wo_obs", "stgnit_wo_obs_stop", "stgnit_wo_code", "stgnit_wo_clu"):
            cells = [_fmt(res["models"].get(model, {}).get(c, {}).get(scene)) for c in ABLATION_CONDITIONS]
            if any(c != "n/a" for c in cells):
                lines.append(f"| {scene} | {LABELS[model]} | " + " | ".join(cells) + " |")
    lines += ["", "## Predicted points inside occupied cells (all K modes, scored pedestrians)", ""]
    lines += ["Only eth and hotel have obstacle maps; univ, zara1, zara2 are evaluated with no known obstacles.", ""]
    lines += ["STGN-IT stops a path before the first occupied cell it would enter (`core/stopping.py`); "
              "\"learned only\" is the network's own second pass without that layer.", ""]
    lines += ["| scene | condition | ground truth | STGN-IT | learned only | w/o obstacle nodes | CVM | CVM-3 |",
              "|---|---|---|---|---|---|---|---|"]
    for scene, models in res["inside_obstacles"].items():
        for c in CONDITIONS:
            vals = [models.get(m, {}).get(c) for m in ("ground_truth", "stgnit", "stgnit_no_stop", "stgnit_wo_obs", "cvm", "cvm3")]
            lines.append(f"| {scene} | {c} | " + " | ".join("n/a" if v is None else f"{100 * v:.2f} %" for v in vals) + " |")
    goals = goal_rows(res)
    if goals:
        lines += ["", "## Goals", "", "| goal | measured | met |", "|---|---|---|"]
        lines += [f"| {g} | {m} | {'yes' if ok else '**no**'} |" for g, m, ok in goals]
    lines += ["", "## Run", ""]
    for key, value in meta.items():
        lines.append(f"- {key}: {value}")
    return "\n".join(lines) + "\n"
