"""Write every figure of the user docs from its results file.

Usage:
    .venv/bin/python scripts/sync_readme_tables.py            # rewrite the generated blocks in place
    .venv/bin/python scripts/sync_readme_tables.py --check    # exit 1 (and name them) if any block is stale
    .venv/bin/python scripts/sync_readme_tables.py --measure-clone   # measure a fresh clone, write its results file

A generated block in a Markdown file (README.md, docs/*.md) is

    <!-- generated: NAME [ARG ...] -->
    ...lines written by BLOCKS[NAME]...
    <!-- /generated -->

Everything between the two markers is replaced by what ``BLOCKS[NAME](repo, *ARGS)`` returns,
read from the results files named in its first line (``stgnit-eval``'s JSON, the bag replays' JSON,
``stgnit-bench``'s results, the shipped checkpoints' stored recipes, the clone measurement).
Text outside the blocks is never touched. ``test/unit/test_doc_figures.py`` fails when a block
differs from what its files give, and when a measured figure stands outside a block.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
#: Markdown files that may hold generated blocks.
DOC_FILES = ("README.md", "docs/*.md")
BEGIN = re.compile(r"^<!-- generated: ([a-z0-9_-]+)((?: [^ ]+)*) -->$")
END = "<!-- /generated -->"

ETH_UCY = "docs/results/eth_ucy.json"
SIM = "docs/results/sim.json"
BAGS = ("sim_doorway", "sim_kiosk", "sim_columns")
BENCH = "docs/results/bench/onnx/bench-cpu-results.json"
BENCH_LOG = "docs/results/bench/onnx/bench-cpu.txt"
CLONE = "docs/results/clone_size.json"
SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
CONDITIONS = ("f", "p", "p-c")
LOSO_WEIGHTS = tuple(f"stgnit_{s}.pt" for s in SCENES)
DEFAULT_WEIGHTS = "stgnit_all.pt"


def load_json(repo: Path, rel: str) -> Any:
    return json.loads((repo / rel).read_text())


def pair(ade: float, fde: float) -> str:
    return f"{ade:.2f}/{fde:.2f}"


def ratio(a: float, b: float) -> str:
    return f"{a / b:.3f}"


def source_line(*files: str) -> str:
    return "Source: " + ", ".join(f"`{f}`" for f in files) + "."


def learned_only(models: dict, cond: str, scene: str) -> dict:
    """The network's own second pass: ``stgnit_no_stop`` where the scene has a map, else ``stgnit`` (identical there)."""
    return models.get("stgnit_no_stop", {}).get(cond, {}).get(scene) or models["stgnit"][cond][scene]


def mean_of(rows: list[dict], key: str) -> float:
    return sum(r[key] for r in rows) / len(rows)


# --- accuracy -------------------------------------------------------------------------------------


def block_accuracy(repo: Path) -> list[str]:
    """The one accuracy table: ETH/UCY five-scene mean, the simulated test scenes, the bundled bags."""
    bag_files = [f"docs/results/{b}.json" for b in BAGS]
    lines = [
        source_line(ETH_UCY, SIM, *bag_files),
        "",
        "| test set | condition | STGN-IT minADE_3/minFDE_3 | network alone (no stop layer) | first path ADE_1/FDE_1 "
        "| CVM ADE/FDE | CVM-3 minADE_3/minFDE_3 | scored (incomplete history) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ev = load_json(repo, ETH_UCY)
    m = ev["models"]
    for cond in CONDITIONS:
        s, cv, c3 = m["stgnit"][cond]["avg"], m["cvm"][cond]["avg"], m["cvm3"][cond]["avg"]
        lo = [learned_only(m, cond, sc) for sc in SCENES]
        n_inc = sum(ev["incomplete"][cond][sc] for sc in SCENES)
        lines.append(
            f"| ETH/UCY, mean of 5 scenes | `{cond}` | {pair(s['ade'], s['fde'])} | {pair(mean_of(lo, 'ade'), mean_of(lo, 'fde'))} "
            f"| {pair(s['ade1'], s['fde1'])} | {pair(cv['ade'], cv['fde'])} | {pair(c3['ade'], c3['fde'])} | {s['n']} ({n_inc}) |"
        )
    sim = load_json(repo, SIM)
    m = sim["models"]
    for cond in CONDITIONS:
        s, cv, c3, lo = m["stgnit"][cond]["sim"], m["cvm"][cond]["sim"], m["cvm3"][cond]["sim"], learned_only(m, cond, "sim")
        label = "`p-c` (sensor view)" if cond == "p-c" else f"`{cond}`"
        lines.append(
            f"| simulated test scenes | {label} | {pair(s['ade'], s['fde'])} | {pair(lo['ade'], lo['fde'])} "
            f"| {pair(s['ade1'], s['fde1'])} | {pair(cv['ade'], cv['fde'])} | {pair(c3['ade'], c3['fde'])} "
            f"| {s['n']} ({sim['incomplete'][cond]['sim']}) |"
        )
    for bag, rel in zip(BAGS, bag_files):
        r = load_json(repo, rel)
        lines.append(
            f"| bag `{bag}` through the node | live tracks | {pair(r['ade'], r['fde'])} | - "
            f"| {pair(r['ade1'], r['fde1'])} | {pair(r['cv']['ade'], r['cv']['fde'])} | {pair(r['cvm3']['ade'], r['cvm3']['fde'])} "
            f"| {r['n']} ({r['n_incomplete']}) |"
        )
    return lines


def block_accuracy_ratios(repo: Path) -> list[str]:
    """Five-scene ratios to the baselines, the top path per scene, the share of points in walls on hotel."""
    ev = load_json(repo, ETH_UCY)
    m = ev["models"]
    parts = []
    for cond in CONDITIONS:
        s, cv, c3 = m["stgnit"][cond]["avg"], m["cvm"][cond]["avg"], m["cvm3"][cond]["avg"]
        parts.append(
            f"`{cond}` {ratio(s['ade'], c3['ade'])} / {ratio(s['fde'], c3['fde'])} x CVM-3 (minADE_3 / minFDE_3), "
            f"{ratio(s['ade1'], cv['ade'])} / {ratio(s['fde1'], cv['fde'])} x CVM (ADE_1 / FDE_1)"
        )
    alone = []
    for cond in CONDITIONS:
        lo, c3 = [learned_only(m, cond, sc) for sc in SCENES], m["cvm3"][cond]["avg"]
        alone.append(f"`{cond}` {ratio(mean_of(lo, 'ade'), c3['ade'])} / {ratio(mean_of(lo, 'fde'), c3['fde'])}")
    extra = []
    if "cvm3_stop" in m:  # both through the stop layer, on the scenes with a map
        extra.append("with the stop layer on both sides, against CVM-3 through it: " + ", ".join(
            f"{sc} `p` {ratio(m['stgnit']['p'][sc]['ade'], m['cvm3_stop']['p'][sc]['ade'])}" for sc in ("eth", "hotel")))
    if "lscv3" in m and "p+jitter" in m["stgnit"]:
        j = m["stgnit"]["p+jitter"]["avg"]
        extra.append(f"`p+jitter` (5 cm on the histories) {ratio(j['ade'], m['lscv3']['p+jitter']['avg']['ade'])} x LSCV-3 "
                     f"(minADE_3), first path {ratio(j['ade1'], m['lscv']['p+jitter']['avg']['ade'])} x LSCV (ADE_1)")
    if "cvm3_smooth" in m:  # the baselines given the histories the network sees (smooth_history)
        extra.append("against CVM-3 on the same smoothed histories: " + ", ".join(
            f"`{c}` {ratio(m['stgnit'][c]['avg']['ade'], m['cvm3_smooth'][c]['avg']['ade'])}" for c in (*CONDITIONS, "p+jitter")))
    per_scene = ", ".join(f"{sc} {ratio(m['stgnit']['p'][sc]['ade1'], m['cvm']['p'][sc]['ade'])}" for sc in SCENES)
    io = ev["inside_obstacles"]["hotel"]
    shares = "; ".join(
        f"`{c}` {100 * io['stgnit'][c]:.2f} % (network alone {100 * io['stgnit_no_stop'][c]:.2f} %, "
        f"ground truth {100 * io['ground_truth'][c]:.2f} %)"
        for c in CONDITIONS
    )
    sc = load_json(repo, "docs/results/scenarios.json")["shares"]
    walls = ", ".join(
        f"{name} {100 * sc[name]['stgnit']:.1f} % (network alone {100 * sc[name]['stgnit_learned']:.1f} %, "
        f"CVM {100 * sc[name]['cvm']:.1f} %)" for name in ("wall", "column")
    )
    return [
        f"- Five-scene mean against the baselines (`{ETH_UCY}`): " + "; ".join(parts) + ".",
        "- The network alone (no stop layer), five-scene mean, minADE_3 / minFDE_3 x CVM-3: " + "; ".join(alone)
        + "".join(f"; {e}" for e in extra) + ".",
        f"- First path ADE_1 against CVM per scene in `p`: {per_scene}.",
        f"- Predicted points (all modes) inside occupied cells on hotel, the scene with the most map: {shares}.",
        f"- Walkers heading straight at a wall or a column (`stgnit-scenarios`, `docs/results/scenarios.json`), "
        f"share of predicted points at or beyond the wall / inside the column: {walls}.",
    ]


def block_demo_caption(repo: Path) -> list[str]:
    rel = "docs/results/sim_doorway.json"
    r = load_json(repo, rel)
    return [
        f"*The bundled bag `sim_doorway` replayed through the node (`make demo`; figures from `{rel}`): "
        f"histories with their occlusion gaps, three predicted paths per person, obstacle nodes over the map. "
        f"{r['n']} predictions scored, {r['n_incomplete']} of them ({100 * r['n_incomplete'] / r['n']:.0f} %) "
        f"for people whose history has gaps; minADE_3 {r['ade']:.2f} m against {r['cvm3']['ade']:.2f} m for CVM-3 "
        f"and {r['cv']['ade']:.2f} m for constant velocity.*"
    ]


def block_demo_replay(repo: Path) -> list[str]:
    """What ``make demo`` prints for the bundled bag, as a sentence."""
    rel = "docs/results/sim_doorway.json"
    r = load_json(repo, rel)
    cv, c3 = r["cv"], r["cvm3"]
    return [
        f"For example `bags/sim_doorway` with the shipped default model (`make demo`; `{rel}`): "
        f"{r['n']} model predictions scored, {r['n_incomplete']} of them with an incomplete history; "
        f"minADE_3 {r['ade']:.3f} / minFDE_3 {r['fde']:.3f} m; on the same predictions constant velocity "
        f"{cv['ade']:.3f} / {cv['fde']:.3f} and CVM-3 {c3['ade']:.3f} / {c3['fde']:.3f} (fan angle {c3['angle_deg']:g} degrees; "
        f"model / CVM-3 = {ratio(r['ade'], c3['ade'])} x ADE, {ratio(r['fde'], c3['fde'])} x FDE), and the model's first path "
        f"alone ADE_1 {r['ade1']:.3f} / FDE_1 {r['fde1']:.3f} m ({ratio(r['ade1'], cv['ade'])} x constant velocity). "
        "Fallbacks are not scored.",
    ]


# --- speed ----------------------------------------------------------------------------------------


def bench_header(repo: Path, rel: str) -> dict[str, str]:
    out = {}
    for line in (repo / rel).read_text().splitlines():
        for key in ("machine", "date", "load average (1, 5, 15 min)"):
            if line.startswith(key + ": "):
                out[key] = line[len(key) + 2 :].strip()
    return out


def block_speed(repo: Path, results: str = BENCH, log: str = BENCH_LOG) -> list[str]:
    """The README's speed table from ``stgnit-bench``'s results JSON and its printed log (machine, date)."""
    rows = load_json(repo, results)
    if isinstance(rows, dict):  # a results file with a header beside its rows
        rows = rows["rows"]
    head = bench_header(repo, log)
    by = {(r["model"], r["n"], r["map"], r["threads"]): r for r in rows}

    def cell(model: str, n: int, mp: bool, th: int) -> str:
        r = by.get((model, n, mp, th))
        return f"{r['p50_ms']:.1f} / {r['p99_ms']:.1f}" if r else "-"

    load = head.get("load average (1, 5, 15 min)", "?")
    busy = " Other processes competed for the CPU (marked BUSY in the log): pessimistic figures." if "BUSY" in load else ""
    lines = [
        source_line(results, log) + f" `make bench` on {head.get('machine', '?')}, {head.get('date', '?')}, load average "
        f"{load.split(' on ')[0]}; one timer tick end to end (both passes, both output messages; the network on ONNX Runtime, "
        f"the default backend), p50 / p99 ms; from 500 pedestrians on a concourse of separate groups.{busy}",
        "",
        "| pedestrians | map | STGN-IT, 1 thread | STGN-IT, 2 threads | first pass only, 1 thread | CVM, 1 thread | peak RSS MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for mp in (False, True):
        for n in sorted({r["n"] for r in rows}):
            if (n in (25, 100)) or ("stgnit", n, mp, 1) not in by:
                continue
            lines.append(
                f"| {n} | {'yes' if mp else 'no'} | {cell('stgnit', n, mp, 1)} | {cell('stgnit', n, mp, 2)} "
                f"| {cell('stgnit_first_pass', n, mp, 1)} | {cell('cvm', n, mp, 1)} | {by[('stgnit', n, mp, 1)]['peak_rss_mb']:.0f} |"
            )
    goals = []
    for n, limit in ((50, 15.0), (200, 40.0), (1000, 250.0)):
        got = [(th, by[("stgnit", n, True, th)]["p99_ms"]) for th in (1, 2) if ("stgnit", n, True, th) in by]
        if got:
            figures = ", ".join(f"{p99:.1f} ms on {th} thread{'s' if th > 1 else ''} ({'met' if p99 <= limit else 'missed'})"
                                for th, p99 in got)
            goals.append(f"p99 at most {limit:.0f} ms at {n} pedestrians with a map: {figures}")
    lines += ["", "The node's latency goals: " + "; ".join(goals) + "."]
    return lines


def block_flood(repo: Path) -> list[str]:
    """``stgnit-bench flood``: real walkers beside a flood of junk markers, one row per cap setting."""
    rel = "docs/results/bench/v2/flood.json"
    d = load_json(repo, rel)
    head = dict(line.split(": ", 1) for line in d["header"] if ": " in line)
    lines = [
        source_line(rel) + f" `stgnit-bench flood` on {head.get('machine', '?')}, {head.get('date', '?')}"
        + (" (other processes were using the CPU: pessimistic)" if "BUSY" in " ".join(d["header"]) else "") + ".",
        "",
        "| `max_tracks` | `max_predicted_tracks` | junk markers per message, Hz | tick p50 / p99 ms | ticks over the period "
        "| the real walkers | refused / evicted / fallback |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["rows"]:
        dr = r["dropped"]
        lines.append(
            f"| {r['max_tracks']} | {r['max_predicted_tracks']} | {r['junk_per_message']}, {r['junk_hz']:g} "
            f"| {r['tick_p50_ms']:.1f} / {r['tick_p99_ms']:.1f} | {r['ticks_over_period']} of {r['ticks']} "
            f"| {r['walkers_all_predicted']} | {dr.get('refused_new_track', 0):,} / {dr.get('evicted_max_tracks', 0):,} "
            f"/ {dr.get('over_max_fallback', 0):,} |"
        )
    return lines


def radius_label(radius: list[float]) -> str:
    tracks, obstacles = radius
    if tracks == 0:
        return "none"
    return f"{tracks:g} m" if obstacles in (0, tracks) else f"{tracks:g} m / {obstacles:g} m"


def block_edge_radius(repo: Path, prefix: str, *extra: str) -> list[str]:
    """Change of minADE_3 against fully connected (%, ``f / p / p-c``) per radius and scene, from
    ``docs/results/edge_radius/<prefix>_<scene>.json`` (``stgnit-bench radius``); ``extra`` files add rows."""
    files = {sc: [f"docs/results/edge_radius/{prefix}_{sc}.json"] for sc in SCENES}
    for rel in extra:
        files[load_json(repo, rel)["scene"]].append(rel)
    acc: dict[str, dict[tuple, dict[str, float]]] = {sc: {} for sc in SCENES}
    for sc, rels in files.items():
        for rel in rels:
            for r in load_json(repo, rel)["accuracy"]:
                acc[sc].setdefault(tuple(r["radius"]), {})[r["condition"]] = r["ade"]
    radii = sorted({rad for sc in SCENES for rad in acc[sc] if rad[0] > 0}, key=lambda r: (-r[0], -(r[1] or r[0])))
    lines = [
        source_line(*(rel for sc in SCENES for rel in files[sc])),
        "",
        "| radius (tracks / obstacles) | " + " | ".join(SCENES) + " |",
        "|---|" + "---|" * len(SCENES),
        "| none: minADE_3 (m) | " + " | ".join(" / ".join(f"{acc[sc][(0.0, 0.0)][c]:.3f}" for c in CONDITIONS) for sc in SCENES) + " |",
    ]
    for rad in radii:
        cells = []
        for sc in SCENES:
            row, base = acc[sc].get(rad), acc[sc][(0.0, 0.0)]
            cells.append(" / ".join(f"{100 * (row[c] / base[c] - 1):+.1f}" for c in CONDITIONS) if row else "")
        lines.append(f"| {radius_label(list(rad))} | " + " | ".join(cells) + " |")
    return lines


# --- training recipe ------------------------------------------------------------------------------


def checkpoint_chain(path: Path) -> tuple[dict, list[dict]]:
    """``(config, [meta of each run, first run first])`` of a checkpoint's warm-start chain."""
    import torch

    ck = torch.load(path, map_location="cpu", weights_only=False)
    chain, meta = [], ck["meta"]
    while meta:
        chain.append(meta)
        meta = (meta.get("init") or {}).get("meta")
    return ck["config"], chain[::-1]


def block_training(repo: Path) -> list[str]:
    """Minutes behind the shipped weights and the recipe values that readers ask for, from the checkpoints."""
    weights = repo / "stgnit_ros/weights"
    loso = [checkpoint_chain(weights / w) for w in LOSO_WEIGHTS]
    cfg_all, chain_all = checkpoint_chain(weights / DEFAULT_WEIGHTS)
    minutes = [sum(m["train"]["max_minutes"] for m in chain) for _, chain in loso]
    last = loso[0][1][-1]["train"]
    fds = sorted({cfg["ordering"]["fd"] for cfg, _ in loso} | {cfg_all["ordering"]["fd"]})
    strides = sorted({chain[-1]["train"]["sim_window_stride"] for _, chain in loso})
    span = f"{min(minutes)}" if min(minutes) == max(minutes) else f"{min(minutes)}-{max(minutes)}"

    def runs(n: int) -> str:
        return "in one run (from scratch)" if n == 1 else f"over {n} warm-started runs"
    return [
        "Source: the recipes stored in `stgnit_ros/weights/*.pt` (`meta`, one entry per warm-started run). "
        f"Training minutes behind the shipped weights, one CPU thread: {span} per "
        f"leave-one-scene-out model {runs(len(loso[0][1]))}, "
        f"{sum(m['train']['max_minutes'] for m in chain_all)} for the default model {runs(len(chain_all))}. "
        f"Their last run: dataset `{loso[0][1][-1]['dataset']}`, `train.sim_window_stride` "
        f"{', '.join(str(s) for s in strides)}, `train.sim_sensor_view` {str(last['sim_sensor_view']).lower()}, "
        f"`train.ema_decay` {last['ema_decay']}, lr {last['lr']}, batch {last['batch_size']}; "
        f"DBSCAN `ordering.fd` {', '.join(f'{x:g}' for x in fds)} (positions only), `ordering.ad` {cfg_all['ordering']['ad']:g} m.",
    ]


#: The decoder sweep's runs (docs/results/sweep/README.md): velocity prior, decoder skip, DBSCAN fd.
SWEEP = {"A": ("on", "on", 1), "B": ("off", "off", 1), "C": ("on", "on", 0), "D": ("on", "off", 1)}


def block_sweep(repo: Path) -> list[str]:
    lines = [
        source_line(*(f"docs/results/sweep/{run}.log.jsonl" for run in SWEEP)),
        "",
        "| run | velocity prior | decoder skip | DBSCAN fd | validation minADE_3 after each epoch |",
        "|---|---|---|---|---|",
    ]
    for run, (prior, skip, fd) in SWEEP.items():
        rows = [json.loads(x) for x in (repo / f"docs/results/sweep/{run}.log.jsonl").read_text().splitlines() if x.strip()]
        figures = ", ".join(f"{r['val_ade']:.3f}" for r in rows)
        lines.append(f"| {run} | {prior} | {skip} | {fd} | {figures} |")
    return lines


def block_bundled_bags(repo: Path) -> list[str]:
    """The bundled bags' contents, from the occlusion report each bag's metadata carries."""
    import yaml

    lines = [
        "Source: the occlusion report (`stgnit.report`, written by `stgnit-convert`) in "
        + ", ".join(f"`bags/{b}/metadata.yaml`" for b in sorted(BAGS)) + "; sizes of the bag folders.",
        "",
        "| bag | layout, seed | pedestrians | observations gt / tracks | hidden | incomplete histories (tracks / gt) | size |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for bag in sorted(BAGS):
        meta = yaml.safe_load((repo / f"bags/{bag}/metadata.yaml").read_text())["rosbag2_bagfile_information"]
        rep = json.loads(meta["custom_data"]["stgnit.report"])
        c, h, sim = rep["counts"], rep["histories"], rep["simulation"]
        size = sum(f.stat().st_size for f in (repo / f"bags/{bag}").iterdir() if f.is_file())
        lines.append(
            f"| `bags/{bag}` | {sim['layout']}, {sim['seed']} | {rep['pedestrians']} | {c['observations_gt']} / "
            f"{c['observations_tracks']} | {100 * c['hidden_total'] / c['observations_gt']:.1f} % | {100 * h['incomplete_share']:.1f} % of "
            f"{h['predicted']} / {100 * h['ground_truth_incomplete_share']:.1f} % | {size / 1e6:.2f} MB ({size:,} bytes) |"
        )
    return lines


# --- repository ------------------------------------------------------------------------------------


def measure_clone(repo: Path) -> dict:
    """Clone ``repo`` afresh into a temporary folder and measure it (``du``, KiB)."""
    def du(path: Path, *extra: str) -> int:
        return int(subprocess.run(["du", "-sk", *extra, str(path)], check=True, capture_output=True, text=True).stdout.split()[0])

    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], check=True, capture_output=True, text=True)
    with tempfile.TemporaryDirectory() as tmp:
        dst = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "--quiet", "--no-local", str(repo), str(dst)], check=True)
        shallow = Path(tmp) / "shallow"
        subprocess.run(["git", "clone", "--quiet", "--depth", "1", f"file://{repo}", str(shallow)], check=True)
        return {"commit": head.stdout.strip(), "git_kib": du(dst / ".git"), "checkout_kib": du(dst, "--exclude=.git"),
                "total_kib": du(dst), "shallow_total_kib": du(shallow)}


def block_clone_size(repo: Path) -> list[str]:
    c = load_json(repo, CLONE)
    return [
        f"A fresh `git clone` is {c['total_kib'] / 1024:.0f} MB: {c['git_kib'] / 1024:.0f} MB of history "
        f"(`.git`, most of it training checkpoints committed before the policy in `checkpoints/README.md`) and "
        f"{c['checkout_kib'] / 1024:.0f} MB of files (measured at commit {c['commit']}: `{CLONE}`, "
        "`scripts/sync_readme_tables.py --measure-clone`). "
        f"`git clone --depth 1`, without the history, is {c['shallow_total_kib'] / 1024:.0f} MB.",
    ]


def block_table(repo: Path, rel: str, index: str = "1") -> list[str]:
    """The ``index``-th (from 1) Markdown table of the results file ``rel`` (a tool's ``.md`` or ``.txt`` output), as it is."""
    lines = (repo / rel).read_text().splitlines()
    found, k = [], 0
    while k < len(lines):
        if lines[k].startswith("|"):
            j = k
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            found.append(lines[k:j])
            k = j
        else:
            k += 1
    return [source_line(rel) + (f" (table {index})" if len(found) > 1 else ""), ""] + found[int(index) - 1]


BLOCKS: dict[str, Callable[..., list[str]]] = {
    "accuracy": block_accuracy,
    "accuracy-ratios": block_accuracy_ratios,
    "demo-caption": block_demo_caption,
    "speed": block_speed,
    "training": block_training,
    "clone-size": block_clone_size,
    "sweep": block_sweep,
    "bundled-bags": block_bundled_bags,
    "demo-replay": block_demo_replay,
    "table": block_table,
    "flood": block_flood,
    "edge-radius": block_edge_radius,
}


# --- the blocks in the files ----------------------------------------------------------------------


def doc_files(repo: Path) -> list[Path]:
    out: list[Path] = []
    for pattern in DOC_FILES:
        out += sorted(repo.glob(pattern))
    return out


def render(lines: list[str], repo: Path, blocks: dict[str, Callable[..., list[str]]] | None = None) -> tuple[list[str], list[str]]:
    """``(new lines, names of the blocks that changed)``; raises ``ValueError`` on an unknown or unclosed block."""
    blocks = BLOCKS if blocks is None else blocks
    out, changed, k = [], [], 0
    while k < len(lines):
        m = BEGIN.match(lines[k])
        out.append(lines[k])
        k += 1
        if not m:
            continue
        name, args = m.group(1), m.group(2).split()
        if name not in blocks:
            raise ValueError(f"unknown generated block {name!r}")
        try:
            end = lines.index(END, k)
        except ValueError:
            raise ValueError(f"generated block {name!r} is not closed with {END!r}") from None
        new = blocks[name](repo, *args)
        if new != lines[k:end]:
            changed.append(" ".join([name, *args]))
        out += new
        k = end
    return out, changed


def stale(repo: Path = REPO) -> dict[str, list[str]]:
    """``{file: [stale block names]}`` over the doc files; empty when every block matches its results files."""
    found = {}
    for path in doc_files(repo):
        _, changed = render(path.read_text().splitlines(), repo)
        if changed:
            found[str(path.relative_to(repo))] = changed
    return found


def main(argv: list[str]) -> int:
    if "--measure-clone" in argv:
        (REPO / CLONE).write_text(json.dumps(measure_clone(REPO), indent=1) + "\n")
    if "--check" in argv:
        found = stale(REPO)
        for name, blocks in found.items():
            print(f"{name}: stale generated blocks {', '.join(blocks)} (run scripts/sync_readme_tables.py)")
        return 1 if found else 0
    for path in doc_files(REPO):
        new, changed = render(path.read_text().splitlines(), REPO)
        if changed:
            path.write_text("\n".join(new) + "\n")
            print(f"{path.relative_to(REPO)}: {', '.join(changed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
