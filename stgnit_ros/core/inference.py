"""Network inference backends: the three stages of STGN-IT on numpy arrays, run by torch or ONNX Runtime.

The predictor (``core/predictor.py``) does everything around the network in numpy and calls a
:class:`Network` for the three stages (``STGNIT.encode_batch_nodes``, ``encode_batch_edges``,
``decode``), each on a numpy :class:`core.graph.GraphBatch`:

- :class:`TorchNetwork`: the ``STGNIT`` module itself (training, evaluation, export; needs torch).
- :class:`OnnxNetwork`: the three ONNX graphs written by ``stgnit-export`` (``learn/export.py``),
  run by ONNX Runtime. Neither this module nor anything the ONNX path imports imports torch.

:func:`load_network` picks one by name (the node's ``backend`` parameter), with a clear error when
the chosen runtime or its files are missing. File layout and tensor names: ``docs/onnx.md``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from stgnit_ros.config import StgnitConfig
from stgnit_ros.core.graph import GraphBatch
from stgnit_ros.core.neighbours import Neighbours

#: Backend names, as the ``backend`` parameter takes them.
BACKENDS = ("onnxruntime", "torch")
#: The three stages, in the order a pass runs them; each is one ONNX graph ``<stem>.<stage>.onnx``.
STAGES = ("nodes", "edges", "decode")
#: Names of the stage tensors that are not :class:`GraphBatch` fields (the batch's fields are the rest).
PAIRS = "pairs"
ENCODINGS = ("nodes", "hidden", "edges")
NEIGHBOUR_FIELDS = ("edge_slot", "sender", "slot_mask")
ROWS = "rows"
OUTPUTS = {"nodes": ("nodes", "hidden"), "edges": ("edges",), "decode": ("paths", "logits")}
#: Edges per ONNX Runtime call of the edge stage: each edge is encoded on its own, so chunks give the same values
#: and bound the GRU's intermediates (about 2.5 MB per chunk) whatever the crowd. The GRU's gates of a chunk stay
#: in the CPU cache: 256 edges cost about 8 % less CPU than 1024 in the edge stage (A/B at 200 pedestrians).
EDGE_CHUNK = 256
#: Allocations of at least this many bytes are memory-mapped (and so returned to the system when freed).
MMAP_THRESHOLD = 1024 * 1024
#: Free memory at the top of the heap is given back to the system only beyond this many bytes: the smaller buffers of
#: a tick (ONNX Runtime's intermediates, below ``MMAP_THRESHOLD``) then reuse the same pages tick after tick instead
#: of faulting in fresh zeroed ones (glibc's default once ``MMAP_THRESHOLD`` is set: 128 KiB).
TRIM_THRESHOLD = 16 * 1024 * 1024


class BackendUnavailable(RuntimeError):
    """The chosen backend's runtime or files are missing (the message says which and how to get them)."""


class Network(Protocol):
    """The network's three stages on numpy arrays (float32 in, float32 out)."""

    name: str

    def encode_nodes(self, batch: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
        """Every node of ``batch``: ``([B, T, N, C]`` embeddings, ``[B, N, H]`` last hidden states)."""

    def encode_edges(self, batch: GraphBatch, pairs: np.ndarray) -> np.ndarray:
        """The edges ``pairs [P, 3]`` (b, i, j; ``P >= 1``) of ``batch``: ``[P, T, C]``."""

    def decode(
        self, batch: GraphBatch, nodes: np.ndarray, hidden: np.ndarray, edges: np.ndarray, neighbours: Neighbours, rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``([B, K, T_pred, N, 2]`` scene-relative paths, ``[B, K, N]`` mode logits); ``rows [B, N]`` bool: the nodes decoded."""


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def onnx_paths(checkpoint: Path | str) -> dict[str, Path]:
    """The exported files of ``checkpoint`` (``<dir>/<stem>.pt``): ``{"config": <stem>.onnx.json, stage: <stem>.<stage>.onnx}``."""
    path = Path(checkpoint)
    stem = path.name[: -len(".onnx.json")] if path.name.endswith(".onnx.json") else path.stem
    out = {"config": path.with_name(f"{stem}.onnx.json")}
    out.update({stage: path.with_name(f"{stem}.{stage}.onnx") for stage in STAGES})
    return out


def decode_feeds(neighbours: Neighbours, rows: np.ndarray) -> dict[str, np.ndarray]:
    """The decode stage's neighbour and row inputs by name."""
    return {"edge_slot": neighbours.edge_slot, "sender": neighbours.sender, "slot_mask": neighbours.mask, ROWS: rows}


class TorchNetwork:
    """The stages run by the torch module ``STGNIT`` (no autograd)."""

    name = "torch"

    def __init__(self, model: Any, device: str = "cpu") -> None:
        import torch

        self._torch = torch
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()

    def _batch(self, batch: GraphBatch) -> GraphBatch:
        t = self._torch
        return GraphBatch(**{k: t.from_numpy(np.ascontiguousarray(v)).to(self.device) for k, v in batch.inputs().items()})

    def _t(self, a: np.ndarray) -> Any:
        return self._torch.from_numpy(np.ascontiguousarray(a)).to(self.device)

    @staticmethod
    def _np(t: Any) -> np.ndarray:
        return t.detach().cpu().numpy()

    def encode_nodes(self, batch: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
        with self._torch.no_grad():
            x, h = self.model.encode_batch_nodes(self._batch(batch))
        return self._np(x), self._np(h)

    def encode_edges(self, batch: GraphBatch, pairs: np.ndarray) -> np.ndarray:
        with self._torch.no_grad():
            return self._np(self.model.encode_batch_edges(self._batch(batch), self._t(pairs)))

    def decode(
        self, batch: GraphBatch, nodes: np.ndarray, hidden: np.ndarray, edges: np.ndarray, neighbours: Neighbours, rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        nb = Neighbours(self._t(neighbours.edge_slot), self._t(neighbours.sender), self._t(neighbours.mask))
        with self._torch.no_grad():
            paths, logits = self.model.decode(self._batch(batch), self._t(nodes), self._t(hidden), self._t(edges), nb, rows=self._t(rows))
        return self._np(paths), self._np(logits)


class OnnxNetwork:
    """The stages run by ONNX Runtime from the files :func:`onnx_paths` names (no torch)."""

    name = "onnxruntime"

    def __init__(self, files: dict[str, Path], threads: int = 1) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # No arena: a tick's intermediates (tens of MB at 200 tracks) go back to the system after each run instead of
        # staying reserved at their peak (the node's resident memory; docs/speed.md).
        opts.enable_cpu_mem_arena = False
        opts.enable_mem_pattern = False
        # Pool threads sleep between ops instead of spinning: the node shares its cores with the rest of the stack.
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.sessions = {s: ort.InferenceSession(str(files[s]), opts, providers=["CPUExecutionProvider"]) for s in STAGES}
        return_freed_memory()
        self.inputs = {s: [i.name for i in sess.get_inputs()] for s, sess in self.sessions.items()}

    def _run(self, stage: str, values: dict[str, np.ndarray]) -> list[np.ndarray]:
        feeds = {name: values[name] for name in self.inputs[stage]}
        return self.sessions[stage].run(list(OUTPUTS[stage]), feeds)

    def encode_nodes(self, batch: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
        x, h = self._run("nodes", batch.inputs())
        return x, h

    def encode_edges(self, batch: GraphBatch, pairs: np.ndarray) -> np.ndarray:
        inputs = batch.inputs()
        pairs = np.ascontiguousarray(pairs, dtype=np.int64)
        parts = [self._run("edges", {**inputs, PAIRS: pairs[lo : lo + EDGE_CHUNK]})[0] for lo in range(0, len(pairs), EDGE_CHUNK)]
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def decode(
        self, batch: GraphBatch, nodes: np.ndarray, hidden: np.ndarray, edges: np.ndarray, neighbours: Neighbours, rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        values = {**batch.inputs(), "nodes": nodes, "hidden": hidden, "edges": edges, **decode_feeds(neighbours, rows)}
        paths, logits = self._run("decode", values)
        return paths, logits


def return_freed_memory() -> bool:
    """Have glibc memory-map allocations of ``MMAP_THRESHOLD`` bytes and more, so that a tick's freed buffers go back
    to the system (its default threshold grows with the buffers freed, and the heap then keeps tens of MB at 200
    tracks: peak RSS of the node 163 instead of 147 MB there, measured). The price: those buffers are mapped and
    zeroed afresh each tick. The heap keeps up to ``TRIM_THRESHOLD`` of free memory at its top, so the smaller
    buffers are not (A/B in one process, 200 tracks with the map: 17 000 -> 5 800 page faults and 122 -> 105 ms CPU
    per tick, peak RSS of the row +5 MB). Process-wide; the runtime path's (the node, the replay) only caller is
    :class:`OnnxNetwork`. False where there is no glibc."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(libc.mallopt(-3, MMAP_THRESHOLD)) and bool(libc.mallopt(-1, TRIM_THRESHOLD))  # M_MMAP_, M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        return False


def backend_available(backend: str) -> bool:
    """Whether the runtime of ``backend`` can be imported here."""
    module = {"onnxruntime": "onnxruntime", "torch": "torch"}.get(backend)
    if module is None:
        return False
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a module set to None in sys.modules (a process where it must not load)
        return False


def load_network(
    checkpoint: Path | str, backend: str = "onnxruntime", device: str = "cpu", threads: int = 1
) -> tuple[Network, StgnitConfig]:
    """The network of ``checkpoint`` (a ``.pt`` written by ``stgnit-train``) run by ``backend``, and its config.

    ``onnxruntime`` reads the exported files beside the checkpoint (:func:`onnx_paths`; the ``.pt``
    itself is only hashed, to refuse files exported from other weights); ``torch`` loads the ``.pt``.
    ``threads``: the backend's CPU threads. Raises :class:`BackendUnavailable` (runtime not installed,
    files missing or stale) or ``ValueError`` (unknown backend).
    """
    path = Path(checkpoint)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if not backend_available(backend):
        extra = {"onnxruntime": "pip install onnxruntime (requirements.txt)",
                 "torch": "pip install '.[train]' (requirements-train.txt)"}[backend]
        raise BackendUnavailable(f"backend {backend!r} is not installed in this Python ({extra}); or set backend to "
                                 f"{[b for b in BACKENDS if b != backend][0]!r}")
    if backend == "torch":
        import torch

        from stgnit_ros.core.model import STGNIT

        torch.set_num_threads(max(1, int(threads)))
        ckpt = torch.load(path, map_location=device, weights_only=False)
        config = StgnitConfig.from_dict(ckpt["config"], checkpoint=True)
        model = STGNIT(config.model)
        model.load_state_dict(ckpt["state_dict"])
        return TorchNetwork(model, device), config
    if device != "cpu":
        raise BackendUnavailable(f"backend 'onnxruntime' runs on the CPU here (device {device!r}): set device to cpu or backend to torch")
    files = onnx_paths(path)
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        raise BackendUnavailable(f"backend 'onnxruntime' needs the exported network of {path}: missing {missing}; "
                                 "run `stgnit-export --all` (or `stgnit-export CHECKPOINT`), or set backend to 'torch'")
    meta = json.loads(files["config"].read_text())
    if path.suffix == ".pt" and path.is_file() and meta.get("checkpoint_sha256") != sha256(path):
        raise BackendUnavailable(f"{files['config'].name} was exported from other weights than {path.name}: "
                                 "rerun `stgnit-export --all` after changing the weights, or set backend to 'torch'")
    return OnnxNetwork(files, threads), StgnitConfig.from_dict(meta["config"], checkpoint=True)
