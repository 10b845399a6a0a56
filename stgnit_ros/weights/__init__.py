"""Shipped trained weights (``<model>_<scene>.pt``; ``stgnit_all.pt`` is the node's default)."""

from __future__ import annotations

from pathlib import Path


def weights_dir() -> Path:
    """Folder of the shipped checkpoints."""
    return Path(__file__).resolve().parent


def default_model_path() -> Path:
    """The model trained on every ETH/UCY recording: the node's default."""
    return weights_dir() / "stgnit_all.pt"
