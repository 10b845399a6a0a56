"""The training recipe: a YAML config (sections model/ordering/obstacles/train) plus ``section.key=value`` overrides."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from stgnit_ros.config import StgnitConfig, TrainConfig, build_dataclass


def _parse_value(text: str) -> Any:
    return yaml.safe_load(text)


def load_config(path: Path | None, overrides: list[str]) -> tuple[StgnitConfig, TrainConfig]:
    """Read a YAML config (sections model/ordering/obstacles/train) plus ``a.b=v`` overrides."""
    data: dict[str, dict[str, Any]] = {}
    if path is not None:
        data = yaml.safe_load(Path(path).read_text()) or {}
    for item in overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"override must look like section.key=value, got {item!r}")
        key, value = item.split("=", 1)
        section, name = key.split(".", 1)
        data.setdefault(section, {})[name] = _parse_value(value)
    unknown = set(data) - {"model", "ordering", "obstacles", "train"}
    if unknown:
        raise ValueError(f"unknown config sections: {sorted(unknown)}")
    cfg = StgnitConfig.from_dict(data)
    train = build_dataclass(TrainConfig, data.get("train", {}))
    return cfg, train


