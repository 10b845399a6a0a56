"""stgnit-train and stgnit-eval end to end on real data (small budgets)."""

import json
from pathlib import Path

import torch

from stgnit_ros.bench.latency import MODELS as BENCH_MODELS
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.learn.recipe import load_config
from stgnit_ros.tools import bench, evaluate, train


def test_train_then_eval_on_a_subset(data_root, tmp_path, capsys):
    out = tmp_path / "run"
    train.main(
        [
            "--test-scene", "hotel", "--out", str(out), "--data-root", str(data_root), "--quiet",
            "--set", "train.epochs=2", "--set", "train.max_steps_per_epoch=3", "--set", "train.threads=1",
        ]
    )  # fmt: skip
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [0, 1]
    assert all(r["val_ade"] > 0 for r in log)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["test_scene"] == "hotel" and summary["train_windows"] > 1000
    TwoPassPredictor.load(out / "best.pt")  # loadable checkpoint

    # Resume continues from the last epoch.
    train.main(
        [
            "--test-scene", "hotel", "--out", str(out), "--data-root", str(data_root), "--quiet", "--resume",
            "--set", "train.epochs=3", "--set", "train.max_steps_per_epoch=2", "--set", "train.threads=1",
        ]
    )  # fmt: skip
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [0, 1, 2]

    # A warm start takes the weights only: with a zero learning rate they come out unchanged,
    # the log starts afresh and the checkpoint says where they came from.
    warm = tmp_path / "warm"
    train.main(
        [
            "--test-scene", "hotel", "--out", str(warm), "--data-root", str(data_root), "--quiet", "--init", str(out / "best.pt"),
            "--set", "train.epochs=1", "--set", "train.max_steps_per_epoch=2", "--set", "train.threads=1", "--set", "train.lr=0",
        ]
    )  # fmt: skip
    src, got = torch.load(out / "best.pt", weights_only=False), torch.load(warm / "best.pt", weights_only=False)
    assert all(torch.equal(src["state_dict"][k], got["state_dict"][k]) for k in src["state_dict"])
    assert got["meta"]["init"]["path"] == str(out / "best.pt") and got["meta"]["init"]["meta"]["epoch"] == src["meta"]["epoch"]
    assert [json.loads(line)["epoch"] for line in (warm / "log.jsonl").read_text().splitlines()] == [0]

    weights = tmp_path / "weights"
    weights.mkdir()
    (weights / "stgnit_hotel.pt").write_bytes((out / "best.pt").read_bytes())
    capsys.readouterr()
    evaluate.main(["--data-root", str(data_root), "--out", str(tmp_path / "eval"), "--weights", str(weights),
                   "--scenes", "hotel", "--max-windows", "15", "--threads", "1", "--quiet"])  # fmt: skip
    printed = capsys.readouterr().out
    assert "## Table 1" in printed and "| hotel | STGN-IT |" in printed
    res = json.loads((tmp_path / "eval" / "results.json").read_text())
    for model in ("stgnit", "cvm", "cvm3"):
        for cond in ("f", "p", "p-c"):
            cell = res["models"][model][cond]["hotel"]
            assert cell["n"] > 0 and 0 < cell["ade"] <= cell["fde"] + 1e-9
            assert cell["ade1"] >= cell["ade"] - 1e-9 and cell["fde1"] >= cell["fde"] - 1e-9  # one path vs the best of K
    for cond in ("f", "p", "p-c"):
        cv = res["models"]["cvm"][cond]["hotel"]
        assert abs(cv["ade1"] - cv["ade"]) < 1e-9  # constant velocity: one path
        # The trained model ranks its modes: a reliability row per probability bin, every scored pedestrian once.
        rows = res["reliability"]["stgnit"][cond]
        assert sum(r["n"] for r in rows) == res["models"]["stgnit"][cond]["hotel"]["n"]
        assert all(r["lo"] <= r["mean_probability"] < r["hi"] + 1e-9 and 0 <= r["top_is_best"] <= 1 for r in rows)
        assert all(r["mean_probability"] >= 1 / 3 - 1e-6 for r in rows)  # the top mode of three
    assert set(res["models"]["stgnit_wo_obs"]) == {"f", "p", "p-c", "p+jitter"}
    # The stronger baselines in every condition; the jittered histories make constant velocity worse than the plain p
    # windows and the least-squares fan better than constant velocity's (the same windows, futures untouched).
    for model in ("cvm3_stop", "lscv", "lscv3"):
        assert {"f", "p", "p-c", "p+jitter"} <= set(res["models"][model])
    jit, plain = res["models"]["cvm"]["p+jitter"]["hotel"], res["models"]["cvm"]["p"]["hotel"]
    assert jit["n"] == plain["n"] and jit["ade"] > plain["ade"]
    assert res["models"]["lscv3"]["p+jitter"]["hotel"]["ade"] < res["models"]["cvm3"]["p+jitter"]["hotel"]["ade"]
    assert "ground_truth" in res["inside_obstacles"]["hotel"]
    assert (tmp_path / "eval" / "hotel.png").stat().st_size > 10_000
    torch.set_num_threads(1)


def test_config_overrides_are_checked(tmp_path):
    cfg, tcfg = load_config(None, ["model.use_codes=false", "train.lr=0.01"])
    assert cfg.model.use_codes is False and tcfg.lr == 0.01
    try:
        load_config(None, ["model.nope=1"])
    except ValueError as err:
        assert "nope" in str(err)
    else:
        raise AssertionError("unknown key accepted")


def test_bench_writes_the_rows_it_prints(small_checkpoint, tmp_path, capsys):
    out, details = tmp_path / "bench-results.json", tmp_path / "bench-details.json"
    args = ["--ticks", "3", "--n", "10,50", "--threads", "1", "--model-path", str(small_checkpoint),
            "--out", str(out), "--details", str(details)]
    assert bench.main(args) == 0
    rows = json.loads(out.read_text())
    keys = {"model", "n", "map", "threads", "backend", "p50_ms", "p99_ms", "peak_rss_mb", "cpu_p50_ms", "cpu_p99_ms"}
    assert all(set(r) == keys for r in rows)
    # Every model at every size, with and without the map; positive latencies and memory.
    assert {(r["model"], r["n"], r["map"]) for r in rows} == {(m, n, mp) for m in BENCH_MODELS for n in (10, 50) for mp in (False, True)}
    assert all(0 < r["p50_ms"] <= r["p99_ms"] and 0 < r["cpu_p50_ms"] <= r["cpu_p99_ms"] and r["peak_rss_mb"] > 0 for r in rows)
    assert {r["backend"] for r in rows if r["model"] == "stgnit"} == {"onnxruntime"}  # the node's default backend
    shares = [d["shares"] for d in json.loads(details.read_text())["rows"] if d["model"] == "stgnit" and d["map"]]
    assert all(s["pass2"] > 0 and abs(sum(s.values()) - 1) < 0.05 for s in shares)  # the second pass ran with the map
    printed = capsys.readouterr().out
    assert "| threads | map | n |" in printed and "goal at 50 pedestrians with the map, 1 thread(s): p99" in printed


def test_weight_average_is_what_is_validated_kept_and_resumed(data_root, tmp_path, small_checkpoint):
    """train.ema_decay: the moving average of the weights is validated and written to best.pt; the
    raw weights and the average both go into last.pt, and a resumed run continues the average."""
    out = tmp_path / "ema"
    args = ["--test-scene", "hotel", "--out", str(out), "--data-root", str(data_root), "--quiet",
            "--set", "train.max_steps_per_epoch=3", "--set", "train.threads=1", "--set", "train.ema_decay=0.9999999"]  # fmt: skip
    train.main([*args, "--init", str(small_checkpoint), "--set", "train.epochs=1"])
    init = torch.load(small_checkpoint, weights_only=False)["state_dict"]
    best, last = torch.load(out / "best.pt", weights_only=False), torch.load(out / "last.pt", weights_only=False)
    moved = [k for k in init if not torch.allclose(last["state_dict"][k], init[k], atol=1e-6)]
    assert moved  # the raw weights trained
    # With a decay this close to 1 the average stays at the starting weights, and that is what is kept.
    assert all(torch.allclose(best["state_dict"][k], init[k], atol=1e-5) for k in init)
    assert all(torch.equal(best["state_dict"][k], last["ema_state_dict"][k]) for k in init)
    train.main([*args, "--resume", "--set", "train.epochs=2"])
    resumed = torch.load(out / "last.pt", weights_only=False)
    assert resumed["epoch"] == 1
    assert all(torch.allclose(resumed["ema_state_dict"][k], init[k], atol=1e-5) for k in init)  # not restarted from the raw weights
    assert any(not torch.equal(resumed["state_dict"][k], last["state_dict"][k]) for k in moved)
    torch.set_num_threads(1)


def test_a_family_file_trains_its_stages_in_order_and_stores_the_recipe(data_root, tmp_path):
    """A family file's stages run in order, each warm-started from the one before, and every checkpoint stores the
    resolved recipe: catches a stage skipped, a stage not starting from the previous one's weights, a stage's own
    settings (here ema_decay) not applied, or a checkpoint whose recorded runs differ from its stored recipe."""
    from stgnit_ros.learn.recipe import history_mismatches

    family = tmp_path / "tiny.yaml"
    default = Path(__file__).resolve().parents[2] / "config" / "train" / "default.yaml"
    family.write_text(f"extends: {default}\nfamily: tiny\nname: tiny_{{scene}}\nscenes: [hotel]\nstages:\n"
                      "  - dataset: eth_ucy\n    train: {max_minutes: 5}\n"
                      "  - dataset: eth_ucy\n    train: {max_minutes: 5, ema_decay: 0.9}\n"
                      "run_time:\n  model: {smooth_history: true}\n")
    out = tmp_path / "run"
    train.main(["--config", str(family), "--test-scene", "hotel", "--out", str(out), "--data-root", str(data_root), "--quiet",
                "--set", "train.epochs=1", "--set", "train.max_steps_per_epoch=2", "--set", "train.threads=1"])
    first = torch.load(out / "stage1" / "best.pt", weights_only=False)
    last = torch.load(out / "best.pt", weights_only=False)
    recipe = last["meta"]["recipe"]
    assert recipe["name"] == "tiny_hotel" and recipe["stage"] == 2 and first["meta"]["recipe"]["stage"] == 1
    assert recipe["train"]["max_steps_per_epoch"] == 2 and recipe["stages"][1]["train"] == {"max_minutes": 5, "ema_decay": 0.9}
    assert last["meta"]["init"]["path"] == str(out / "stage1" / "best.pt")
    assert last["meta"]["train"]["ema_decay"] == 0.9 and first["meta"]["train"]["ema_decay"] == 0.0
    assert history_mismatches(recipe, last["meta"]) == []
    assert "ema_state_dict" in torch.load(out / "last.pt", weights_only=False)
    # the run-time settings: in the shipped best.pt only, the stages trained without them
    assert last["config"]["model"]["smooth_history"] is True and recipe["run_time"] == {"model": {"smooth_history": True}}
    assert last["meta"]["trained_config"]["model"]["smooth_history"] is False
    assert first["config"]["model"]["smooth_history"] is False
