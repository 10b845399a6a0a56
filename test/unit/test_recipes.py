"""One home for the training recipe: ``config/train/<family>.yaml`` is what the shipped models were trained with,
and each shipped checkpoint stores it (``meta["recipe"]``), weights untouched."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import torch

from stgnit_ros.config import StgnitConfig
from stgnit_ros.learn.recipe import (
    RECIPE_DIR,
    find_recipe,
    history_mismatches,
    load_config,
    normalize_recipe,
    read_config_file,
    resolve_recipe,
    shipped_config,
    stage_settings,
)
from stgnit_ros.weights import weights_dir

REPO = Path(__file__).resolve().parents[2]
SHIPPED = sorted(weights_dir().glob("*.pt"))
DIGESTS = json.loads((REPO / "test" / "data" / "shipped_weights_sha256.json").read_text())


def weights_sha256(state_dict: dict[str, torch.Tensor]) -> str:
    """As ``scripts/store_recipes.py``: every tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module", params=SHIPPED, ids=lambda p: p.stem)
def shipped(request: pytest.FixtureRequest) -> tuple[Path, dict]:
    return request.param, torch.load(request.param, map_location="cpu", weights_only=False)


def test_every_family_is_shipped() -> None:
    """Catches a family file (or a scene or variant of one) that names no shipped checkpoint, or a shipped checkpoint
    no family file names."""
    names = set()
    for path in sorted(RECIPE_DIR.glob("*.yaml")):
        data = read_config_file(path)
        for scene in data["scenes"]:
            for variant in data.get("variants") or [None]:
                names.add(resolve_recipe(data, scene, variant)["name"])
    assert names == {p.stem for p in SHIPPED}
    assert {p.stem for p in RECIPE_DIR.glob("*.yaml")} == {"default", "loso", "ablations"}


def test_the_stored_recipe_equals_its_yaml(shipped: tuple[Path, dict]) -> None:
    """Catches a YAML edited away from the shipped model's recipe (or a checkpoint retrained without storing it)."""
    path, ckpt = shipped
    stored = normalize_recipe(ckpt["meta"]["recipe"])  # settings added since: their defaults
    stage = stored.pop("stage")
    recipe = find_recipe(path.stem)
    assert stored == recipe
    assert stage == len(recipe["stages"])
    assert ckpt["meta"]["recipe"]["stages"] == recipe["stages"]


def test_the_recipe_is_what_the_checkpoint_was_trained_with(shipped: tuple[Path, dict]) -> None:
    """Catches a recipe that differs from the checkpoint's own record: its settings, and per warm-started run the
    dataset, test scene, processes and every train setting (e.g. the leave-one-scene-out models' last stage with
    sim_window_stride 18)."""
    path, ckpt = shipped
    recipe = normalize_recipe(ckpt["meta"]["recipe"])
    trained = ckpt["meta"].get("trained_config", ckpt["config"])  # before the run-time settings were written in
    assert StgnitConfig.from_dict(trained, checkpoint=True) == stage_settings(recipe, 0)[0]
    assert StgnitConfig.from_dict(ckpt["config"], checkpoint=True) == shipped_config(recipe)
    assert history_mismatches(recipe, ckpt["meta"]) == []


def test_storing_the_recipe_left_the_weights_bit_identical(shipped: tuple[Path, dict]) -> None:
    """Catches a weight changed by rewriting the checkpoint: the digest of every tensor as before the recipes were
    stored (test/data/shipped_weights_sha256.json)."""
    path, ckpt = shipped
    assert weights_sha256(ckpt["state_dict"]) == DIGESTS[path.name]


def test_the_exported_network_names_the_rewritten_checkpoint(shipped: tuple[Path, dict]) -> None:
    """Catches an ``.onnx.json`` left naming the checkpoint's old bytes: the node's ONNX Runtime backend would refuse
    the shipped model."""
    path, _ = shipped
    meta = json.loads(path.with_name(f"{path.stem}.onnx.json").read_text())
    assert meta["checkpoint_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_setting_added_later_does_not_break_a_stored_recipe() -> None:
    """Catches a stored recipe that no longer compares once a new option (default off) exists: normalising fills it
    in, while a changed value still differs."""
    recipe = find_recipe("stgnit_hotel")
    old = {**recipe, "model": {k: v for k, v in recipe["model"].items() if k != "winner"},
           "train": {k: v for k, v in recipe["train"].items() if k != "augment_jitter"}}
    assert normalize_recipe(old) == recipe
    assert normalize_recipe({**old, "train": {**old["train"], "lr": 0.01}}) != recipe


def test_resolving_a_family() -> None:
    """Catches per-scene values, variants or overrides resolved wrongly, and an unknown scene or variant accepted."""
    loso = read_config_file(RECIPE_DIR / "loso.yaml")
    zara2 = resolve_recipe(loso, "zara2")
    assert [st["train"].get("max_minutes") for st in zara2["stages"]] == [22, 18]
    assert zara2["stages"][-1]["train"]["sim_window_stride"] == 18 and zara2["train"]["sim_window_stride"] == 3
    assert zara2["model"] == resolve_recipe(read_config_file(RECIPE_DIR / "default.yaml"))["model"]
    quick = resolve_recipe(loso, "hotel", None, ["train.max_minutes=0.5", "model.num_modes=2"])
    assert all("max_minutes" not in st["train"] for st in quick["stages"]) and quick["train"]["max_minutes"] == 0.5
    assert quick["model"]["num_modes"] == 2
    ablations = read_config_file(RECIPE_DIR / "ablations.yaml")
    wo_clu = resolve_recipe(ablations, "univ", "wo_clu")
    assert wo_clu["name"] == "stgnit_wo_clu_univ" and wo_clu["ordering"]["enabled"] is False
    # the ablations are the leave-one-scene-out network and its first stage only (compared with that stage)
    assert [st["train"].get("max_minutes") for st in wo_clu["stages"]] == [22]
    assert wo_clu["stages"][0] == zara2["stages"][0]
    assert wo_clu["model"] == zara2["model"] and wo_clu["model"]["agent_frame"] is True
    wo_code = resolve_recipe(ablations, "hotel", "wo_code")
    assert wo_code["model"] == {**zara2["model"], "use_codes": False} and wo_code["ordering"] == zara2["ordering"]
    for bad in (lambda: resolve_recipe(loso, "all"), lambda: resolve_recipe(ablations, "hotel"),
                lambda: resolve_recipe(ablations, "hotel", "wo_obs"), lambda: resolve_recipe(loso, "hotel", "wo_code")):
        with pytest.raises(ValueError):
            bad()


def test_the_one_stage_config_is_the_default_models_last_stage() -> None:
    """Catches config/train.yaml (one stage, for measurements) drifting from the default model's last stage."""
    cfg, tcfg = load_config(REPO / "config" / "train.yaml", [])
    default = resolve_recipe(read_config_file(RECIPE_DIR / "default.yaml"))
    last_cfg, last_train, _ = stage_settings(default, len(default["stages"]) - 1)
    assert cfg == last_cfg
    assert {**tcfg.__dict__, "max_minutes": None} == {**last_train.__dict__, "max_minutes": None}
