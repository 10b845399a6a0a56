"""The training recipe: a YAML config (sections model/ordering/obstacles/train) plus ``section.key=value`` overrides.

A family file (``config/train/<family>.yaml``: ``default``, ``loso``, ``ablations``) describes how the shipped
models of one family were trained, completely: every setting of the four sections, and the ``stages`` run in
order, each warm-started from the previous one's best weights. It may ``extends:`` another family file (its keys
replace the base's; sections merge key by key), names its models (``name: stgnit_{variant}_{scene}``) and test
scenes (``scenes``), and may define ``variants`` (sections merged over the recipe's). A stage's ``train`` entries
replace the section's for that stage; an entry given per scene (``{hotel: 16, univ: 12}``) takes the test scene's.
``run_time`` (sections model / ordering / obstacles) holds settings that every stage trains without and the shipped
checkpoint runs with (e.g. an input pre-process measured on the trained weights): :func:`shipped_config`.

:func:`resolve_recipe` turns a family file, a test scene and a variant into the recipe of one model (a plain
dict); :func:`run_recipe` trains it, and every checkpoint it writes stores that dict as ``meta["recipe"]`` (with
``stage``: the stages done). A plain config (no ``stages``) is a recipe of one stage (:func:`single_stage_recipe`).
A setting a family file leaves out takes its dataclass default (off), and so does one added after a checkpoint
stored its recipe (:func:`normalize_recipe`).
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path
from typing import Any

import yaml

from stgnit_ros.config import StgnitConfig, TrainConfig, build_dataclass

#: The settings sections of a config file.
SECTIONS = ("model", "ordering", "obstacles", "train")
#: The keys of a family file beside the sections.
FAMILY_KEYS = frozenset({"extends", "family", "name", "scenes", "stages", "variants", "run_time"})
#: The sections a family file's ``run_time`` may set: settings of the shipped checkpoint that act on the trained
#: weights at run time (written into the last stage's ``best.pt`` after training), not used by any stage.
RUN_TIME_SECTIONS = ("model", "ordering", "obstacles")


def _parse_value(text: str) -> Any:
    return yaml.safe_load(text)


def parse_overrides(overrides: list[str]) -> dict[str, dict[str, Any]]:
    """``["train.lr=0.01", ...]`` -> ``{"train": {"lr": 0.01}}`` (values read as YAML)."""
    data: dict[str, dict[str, Any]] = {}
    for item in overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"override must look like section.key=value, got {item!r}")
        key, value = item.split("=", 1)
        section, name = key.split(".", 1)
        data.setdefault(section, {})[name] = _parse_value(value)
    return data


def read_config_file(path: Path | str) -> dict[str, Any]:
    """A config file as a dict, with ``extends:`` resolved (the base's keys replaced by the file's; sections merged)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text()) or {}
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    base = read_config_file(path.parent / base_name)
    for key, value in data.items():
        if key in SECTIONS:
            base[key] = {**base.get(key, {}), **value}
        else:
            base[key] = value
    return base


def load_config(path: Path | None, overrides: list[str]) -> tuple[StgnitConfig, TrainConfig]:
    """Read a YAML config (sections model/ordering/obstacles/train; a family file's sections, its stages left out)
    plus ``a.b=v`` overrides."""
    data: dict[str, Any] = read_config_file(path) if path is not None else {}
    data = {k: v for k, v in data.items() if k not in FAMILY_KEYS}
    for section, values in parse_overrides(overrides).items():
        data.setdefault(section, {}).update(values)
    unknown = set(data) - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown config sections: {sorted(unknown)}")
    cfg = StgnitConfig.from_dict(data)
    train = build_dataclass(TrainConfig, data.get("train", {}))
    return cfg, train


def _per_scene(value: Any, scene: str) -> Any:
    if isinstance(value, dict):
        if scene not in value:
            raise ValueError(f"no value for test scene {scene!r} in {value}")
        return value[scene]
    return value


def resolve_recipe(data: dict[str, Any], scene: str | None = None, variant: str | None = None,
                   overrides: list[str] | None = None) -> dict[str, Any]:
    """The recipe of one model of the family file ``data`` (:func:`read_config_file`): test ``scene`` (None: the
    family's only one), ``variant`` (required where the family has variants), ``overrides`` (``section.key=value``;
    a train override applies to every stage).

    Returns ``{"family", "name", "test_scene", "variant", "model", "ordering", "obstacles", "train", "stages"}`` with
    every setting of the four sections (dataclass defaults filled in) and each stage as ``{"dataset", "processes",
    "train"}`` (its own entries, per-scene values resolved). Raises ValueError for an unknown scene or variant.
    """
    scenes = list(data.get("scenes") or ["all"])
    if scene is None:
        if len(scenes) != 1:
            raise ValueError(f"family {data.get('family')!r}: give a test scene, one of {scenes}")
        scene = scenes[0]
    if scene not in scenes:
        raise ValueError(f"family {data.get('family')!r} has test scenes {scenes}, not {scene!r}")
    variants = data.get("variants") or {}
    if variants and variant not in variants:
        raise ValueError(f"family {data.get('family')!r}: give a variant, one of {sorted(variants)}")
    if variant is not None and not variants:
        raise ValueError(f"family {data.get('family')!r} has no variants (got {variant!r})")
    sections = {s: dict(data.get(s) or {}) for s in SECTIONS}
    for section, values in (variants.get(variant) or {}).items():
        sections[section].update(values)
    stages = [{"dataset": st["dataset"], "processes": int(st.get("processes", 1)),
               "train": {k: _per_scene(v, scene) for k, v in (st.get("train") or {}).items()}}
              for st in data.get("stages") or []]
    for section, values in parse_overrides(overrides or []).items():
        sections.setdefault(section, {}).update(values)
        if section == "train":
            for st in stages:
                st["train"] = {k: v for k, v in st["train"].items() if k not in values}
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown config sections: {sorted(unknown)}")
    full = StgnitConfig.from_dict(sections).to_dict()
    full["train"] = build_dataclass(TrainConfig, sections["train"]).__dict__.copy()
    for st in stages:
        build_dataclass(TrainConfig, {**full["train"], **st["train"]})  # every stage's settings are valid
    run_time = {k: dict(v) for k, v in (data.get("run_time") or {}).items()}
    if set(run_time) - set(RUN_TIME_SECTIONS):
        raise ValueError(f"run_time sections must be among {RUN_TIME_SECTIONS}, got {sorted(run_time)}")
    name = str(data.get("name", "stgnit_{scene}")).format(scene=scene, variant=variant)
    recipe = {"family": data.get("family", "config"), "name": name, "test_scene": scene, "variant": variant, **full,
              "stages": stages, "run_time": run_time}
    shipped_config(recipe)  # the run-time settings are valid
    return recipe


def shipped_config(recipe: dict[str, Any]) -> StgnitConfig:
    """The settings the shipped checkpoint of ``recipe`` runs with: the trained ones with ``run_time`` over them."""
    run_time = recipe.get("run_time") or {}
    return StgnitConfig.from_dict({s: {**recipe[s], **run_time.get(s, {})} for s in RUN_TIME_SECTIONS})


def set_shipped_config(ckpt: dict[str, Any], recipe: dict[str, Any]) -> None:
    """Give the loaded checkpoint ``ckpt`` the settings :func:`shipped_config` of ``recipe`` (weights untouched); with
    run-time settings, the ones it was trained with stay in ``meta["trained_config"]`` (kept from the first time)."""
    if recipe.get("run_time"):
        ckpt["meta"].setdefault("trained_config", copy.deepcopy(ckpt["config"]))
    ckpt["config"] = shipped_config(recipe).to_dict()


def apply_run_time(checkpoint: Path, recipe: dict[str, Any]) -> None:
    """Write ``recipe``'s ``run_time`` settings into the file ``checkpoint`` (:func:`set_shipped_config`); nothing to
    do without run-time settings."""
    import torch

    if not recipe.get("run_time"):
        return
    ckpt = torch.load(checkpoint, map_location="cpu", weights_only=False)
    set_shipped_config(ckpt, recipe)
    torch.save(ckpt, checkpoint)


def normalize_recipe(recipe: dict[str, Any]) -> dict[str, Any]:
    """``recipe`` (e.g. one stored in a checkpoint) with its sections as the current dataclasses read them: settings
    added since it was written get their defaults (off), renamed keys their new names; stages as they are."""
    out = copy.deepcopy(recipe)
    full = StgnitConfig.from_dict({s: recipe.get(s, {}) for s in ("model", "ordering", "obstacles")}).to_dict()
    out.update(full, train=build_dataclass(TrainConfig, dict(recipe.get("train", {}))).__dict__.copy())
    out.setdefault("run_time", {})
    return out


def single_stage_recipe(path: Path | None, overrides: list[str], dataset: str, test_scene: str) -> dict[str, Any]:
    """A plain config (no ``stages``) as a recipe of one stage on ``dataset``."""
    data = {k: v for k, v in (read_config_file(path) if path is not None else {}).items() if k in SECTIONS}
    family = Path(path).stem if path is not None else "defaults"
    return resolve_recipe({**data, "family": family, "name": "stgnit", "scenes": [test_scene],
                           "stages": [{"dataset": dataset}]}, test_scene, None, overrides)


def stage_settings(recipe: dict[str, Any], k: int) -> tuple[StgnitConfig, TrainConfig, str]:
    """``(model config, train config, dataset)`` of stage ``k`` (0-based) of ``recipe``."""
    stage = recipe["stages"][k]
    cfg = StgnitConfig.from_dict({s: recipe[s] for s in ("model", "ordering", "obstacles")})
    return cfg, build_dataclass(TrainConfig, {**recipe["train"], **stage["train"]}), stage["dataset"]


def stage_dir(out: Path, k: int, n: int) -> Path:
    """Output folder of stage ``k`` (0-based) of ``n``: ``out/stage<k+1>``, the last one ``out`` itself."""
    return out if k == n - 1 else out / f"stage{k + 1}"


def run_recipe(recipe: dict[str, Any], out: Path, data_root: Path, resume: bool = False, progress: bool = True,
               cache_dir: Path | None = None, init: Path | None = None) -> dict[str, Any]:
    """Train ``recipe``'s stages in order, each warm-started from the previous stage's ``best.pt`` (the first from
    ``init``, if given); returns the last stage's summary.

    With ``resume``, a stage before the last whose folder holds ``summary.json`` is done and skipped; the first one
    not done (or the last) continues its ``last.pt``. Each checkpoint stores ``recipe`` (with ``stage``: the stages done) in ``meta``.
    """
    from stgnit_ros.learn.training import train

    n = len(recipe["stages"])
    test_scene = None if recipe["test_scene"] == "all" else recipe["test_scene"]
    previous = init
    summary: dict[str, Any] = {}
    for k in range(n):
        folder = stage_dir(out, k, n)
        cfg, tcfg, dataset = stage_settings(recipe, k)
        done = folder / "summary.json"
        if resume and k < n - 1 and done.exists():
            summary = json.loads(done.read_text())
            previous = folder / "best.pt"
            continue
        if not resume and k < n - 1 and folder.exists():
            shutil.rmtree(folder)
        if progress:
            print(f"stage {k + 1} of {n}: {dataset}, {tcfg.max_minutes:g} min -> {folder}", flush=True)
        stored = {**copy.deepcopy(recipe), "stage": k + 1}
        summary = train(cfg, tcfg, None if dataset == "sim" else test_scene, folder, data_root, resume=resume,
                        progress=progress, dataset=dataset, cache_dir=cache_dir,
                        init=previous if not (resume and (folder / "last.pt").exists()) else None, recipe=stored)
        previous = folder / "best.pt"
    apply_run_time(stage_dir(out, n - 1, n) / "best.pt", recipe)
    return summary


#: The family files of the shipped models (a source checkout's ``config/train``).
RECIPE_DIR = Path(__file__).resolve().parents[2] / "config" / "train"


def find_recipe(name: str, folder: Path = RECIPE_DIR) -> dict[str, Any]:
    """The recipe of the model named ``name`` (a checkpoint's stem, e.g. ``stgnit_wo_code_hotel``) among the family
    files in ``folder``; ValueError when none or several name it."""
    found = []
    for path in sorted(folder.glob("*.yaml")):
        data = read_config_file(path)
        for scene in data.get("scenes") or ["all"]:
            for variant in data.get("variants") or [None]:
                recipe = resolve_recipe(data, scene, variant)
                if recipe["name"] == name:
                    found.append(recipe)
    if len(found) != 1:
        raise ValueError(f"{len(found)} family files in {folder} name the model {name!r}")
    return found[0]


def stage_history(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``meta`` of each run that made a checkpoint, oldest first (a warm start's ``meta["init"]["meta"]`` chain)."""
    out = []
    while meta:
        out.append(meta)
        meta = (meta.get("init") or {}).get("meta") or {}
    return out[::-1]


def history_mismatches(recipe: dict[str, Any], meta: dict[str, Any]) -> list[str]:
    """Where a checkpoint's recorded training (``meta``: datasets, test scene, processes and train settings of each
    warm-started run) differs from ``recipe``'s stages; empty when the recipe is what it was trained with.

    A setting a run did not record (the option did not exist yet) counts as its dataclass default."""
    history = stage_history(meta)
    if len(history) != len(recipe["stages"]):
        return [f"{len(history)} runs recorded, the recipe has {len(recipe['stages'])} stages"]
    defaults = TrainConfig().__dict__
    problems = []
    for k, (run, stage) in enumerate(zip(history, recipe["stages"])):
        where = f"stage {k + 1}"
        if run.get("dataset") != stage["dataset"]:
            problems.append(f"{where}: dataset {run.get('dataset')!r}, recipe {stage['dataset']!r}")
        if run.get("test_scene") != recipe["test_scene"]:
            problems.append(f"{where}: test scene {run.get('test_scene')!r}, recipe {recipe['test_scene']!r}")
        if int(run.get("processes", 1)) != stage["processes"]:
            problems.append(f"{where}: {run.get('processes')} processes, recipe {stage['processes']}")
        expected = stage_settings(recipe, k)[1].__dict__
        recorded = run.get("train", {})
        for key, value in expected.items():
            got = recorded.get(key, defaults[key])
            if got != value:
                problems.append(f"{where}: train.{key} = {got!r}, recipe {value!r}")
        problems += [f"{where}: train.{key} recorded, no such setting now" for key in set(recorded) - set(expected)]
    return problems
