"""Export a trained STGN-IT checkpoint to ONNX: its three stages as three graphs, and a sidecar JSON.

``<stem>.nodes.onnx``, ``<stem>.edges.onnx`` and ``<stem>.decode.onnx`` are ``STGNIT.encode_batch_nodes``,
``encode_batch_edges`` and ``decode`` (both passes use them: pass 2 encodes only its new nodes and
edges and decodes again, the mode head included); ``<stem>.onnx.json`` holds the model config,
the checkpoint's SHA-256 and every tensor's name, dtype and shape. The inputs of each graph
are taken from the stage calls of a real two-pass prediction (:class:`RecordingNetwork`), so they
are the :class:`core.graph.GraphBatch` fields the shipped network has, whatever they are; sizes of
scenes, nodes, edges and neighbour slots are dynamic. Layout and names: ``docs/onnx.md``.
"""

from __future__ import annotations

import copy
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from stgnit_ros.core.graph import GraphBatch, batch_from_inputs, node_axis
from stgnit_ros.core.inference import (
    ENCODINGS,
    NEIGHBOUR_FIELDS,
    OUTPUTS,
    PAIRS,
    ROWS,
    STAGES,
    TorchNetwork,
    decode_feeds,
    load_network,
    onnx_paths,
    sha256,
)
from stgnit_ros.core.model import STGNIT, ChannelledSTGCN, StateReadoutGRU, _node_rows, take_rows
from stgnit_ros.core.neighbours import Neighbours
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import TwoPassPredictor

#: ONNX operator set of the exported graphs (ONNX Runtime 1.14 and later run it).
OPSET = 17


class RecordingNetwork:
    """A :class:`core.inference.Network` that runs another and keeps each stage's last inputs by name."""

    def __init__(self, network: Any) -> None:
        self.network = network
        self.name = network.name
        self.calls: dict[str, dict[str, np.ndarray]] = {}

    def encode_nodes(self, batch: GraphBatch) -> tuple[np.ndarray, np.ndarray]:
        self.calls["nodes"] = dict(batch.inputs())
        return self.network.encode_nodes(batch)

    def encode_edges(self, batch: GraphBatch, pairs: np.ndarray) -> np.ndarray:
        self.calls["edges"] = {**batch.inputs(), PAIRS: pairs}
        return self.network.encode_edges(batch, pairs)

    def decode(self, batch: GraphBatch, nodes: np.ndarray, hidden: np.ndarray, edges: np.ndarray, neighbours: Neighbours,
               rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.calls["decode"] = {**batch.inputs(), "nodes": nodes, "hidden": hidden, "edges": edges, **decode_feeds(neighbours, rows)}
        return self.network.decode(batch, nodes, hidden, edges, neighbours, rows)


#: Largest edge score (an edge embedding channel) for which the exported graph convolution takes the softmax
#: without subtracting each row's maximum: exp(60) summed over thousands of edges stays far from float32's range.
UNSHIFTED_SCORE_LIMIT = 60.0


class SegmentSum(torch.autograd.Function):
    """``out = zeros`` with ``vals [E, ...]`` added into row ``recv [E]`` (repeated rows add up); exported as ONNX
    ``ScatterND`` with ``reduction="add"`` (opset 16), which sums repeated indices (``index_add`` has no export)."""

    @staticmethod
    def forward(ctx: Any, zeros: torch.Tensor, recv: torch.Tensor, vals: torch.Tensor) -> torch.Tensor:  # noqa: ARG004
        return zeros.index_add(0, recv, vals)

    @staticmethod
    def symbolic(g: Any, zeros: Any, recv: Any, vals: Any) -> Any:
        axis = g.op("Constant", value_t=torch.tensor([1], dtype=torch.long))
        return g.op("ScatterND", zeros, g.op("Unsqueeze", recv, axis), vals, reduction_s="add")


class EdgeListSTGCN(nn.Module):
    """The exported form of a :class:`core.model.ChannelledSTGCN` (same weights, same outputs to float rounding):
    the messages run over the list of real edges instead of every slot of the ``[R, D]`` neighbour tables, and
    sum per receiving node with one ``ScatterND``.

    ``D`` is the largest in-degree, so the tables are mostly empty slots where degrees vary (about half at 200
    tracks, with obstacle nodes): the slot form computes ``[R, D, T, C]`` tensors, this one ``[P, T, C]``. The
    softmax weights ``exp(a) / (1 + sum exp(a))`` (the self loop's logit 0) are taken without the row maximum
    subtracted, which is exact when the scores are bounded: :func:`edge_score_bound` (``GRU_af``'s read-out of a
    hidden state in (-1, 1)) at most :data:`UNSHIFTED_SCORE_LIMIT`.
    """

    def __init__(self, conv: ChannelledSTGCN) -> None:
        super().__init__()
        self.conv = conv

    def forward(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        c = self.conv
        y = c.act(c.self_w(x) + self.messages(x, edges, neighbours))
        y = c.tcn(y.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return c.out_act(y + x)

    def messages(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        """``ChannelledSTGCN.messages`` over the edge list: ``[B, T, N, C]``."""
        c = self.conv
        b, t_len, n, ch = x.shape
        rows, d = neighbours.mask.shape
        filled = torch.nonzero(neighbours.mask)  # [P, 2] (receiving row, slot) of every edge
        slot = filled[:, 0] * d + filled[:, 1]
        afc = take_rows(edges, neighbours.edge_slot.reshape(-1).index_select(0, slot))  # [P, T, C]
        sent = take_rows(_node_rows(c.nb_w(x)), neighbours.sender.reshape(-1).index_select(0, slot))
        if c.edge_w is not None:
            sent = sent + c.edge_w(afc)
        w = torch.exp(afc)
        zeros = x.new_zeros(rows, t_len, ch)
        msg = SegmentSum.apply(zeros, filled[:, 0], w * sent) / (SegmentSum.apply(zeros, filled[:, 0], w) + 1.0)
        return msg.reshape(b, n, t_len, ch).permute(0, 2, 1, 3)


class TimeMajorReadoutGRU(nn.Module):
    """The exported form of a :class:`core.model.StateReadoutGRU` (same weights, same outputs): its GRU runs
    time-major and the read-out ``phi_c`` is applied before the result is put back batch-first, so the graph
    transposes the ``C``-channel output instead of the ``H``-channel hidden states (64 against 9 floats per
    row and step)."""

    def __init__(self, readout: StateReadoutGRU) -> None:
        super().__init__()
        gru = readout.gru
        self.gru = nn.GRU(gru.input_size, gru.hidden_size, batch_first=False, bidirectional=gru.bidirectional)
        self.gru.load_state_dict(gru.state_dict())
        self.fill, self.hidden = readout.fill, readout.hidden

    def forward(self, emb: torch.Tensor, observed: torch.Tensor | None = None,
                need_hidden: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:  # noqa: ARG002 - as StateReadoutGRU
        h_all, _ = self.gru(emb.transpose(0, 1))  # [T, R, H']
        return self.fill(h_all).transpose(0, 1), (h_all[-1] if need_hidden else None)


class SkipInputGRU(nn.Module):
    """The exported form of the decoder's ``BiGRU`` (an ``nn.GRU``: one layer, batch-first, with biases) when its
    input is ``[dec, h]`` with ``h`` the same at every step (``decoder_skip``: the node's last ``GRU_vf`` state,
    repeated over ``T_pred``): the GRU as plain ops, ``h``'s share of the input projection computed once per row
    instead of once per step (64 of the 71 input columns), same outputs to float rounding.
    ``forward(x [R, T, I])`` -> ``([R, T, D * H]``, ``[D, R, H])`` as ``nn.GRU``; ``x[:, :, split:]`` must not vary
    over time."""

    def __init__(self, gru: nn.GRU, split: int) -> None:
        super().__init__()
        if gru.num_layers != 1 or not gru.batch_first or not gru.bias:
            raise ValueError("SkipInputGRU takes a one-layer, batch-first GRU with biases")
        self.hidden, self.split = gru.hidden_size, int(split)
        self.directions = 2 if gru.bidirectional else 1
        h = self.hidden
        for d in range(self.directions):
            sfx = "_reverse" if d else ""
            w_ih, w_hh = getattr(gru, f"weight_ih_l0{sfx}").detach(), getattr(gru, f"weight_hh_l0{sfx}").detach()
            b_ih, b_hh = getattr(gru, f"bias_ih_l0{sfx}").detach(), getattr(gru, f"bias_hh_l0{sfx}").detach()
            bias = b_ih.clone()
            bias[: 2 * h] += b_hh[: 2 * h]  # the reset and update gates add both biases; the new gate's stays apart
            self.register_buffer(f"w_step{d}", w_ih[:, :split].t().contiguous())  # [S, 3H]
            self.register_buffer(f"w_const{d}", w_ih[:, split:].t().contiguous())  # [I - S, 3H]
            self.register_buffer(f"bias{d}", bias)
            self.register_buffer(f"w_hh{d}", w_hh.t().contiguous())  # [H, 3H]
            self.register_buffer(f"b_hn{d}", b_hh[2 * h :].clone())

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h_size, t_len = self.hidden, x.shape[1]
        steps = x[:, :, : self.split].transpose(0, 1)  # [T, R, S]
        const = x[:, 0, self.split :]  # [R, I - S]
        outs, last = [], []
        for d in range(self.directions):
            w_hh, b_hn = getattr(self, f"w_hh{d}"), getattr(self, f"b_hn{d}")
            per_row = torch.matmul(const, getattr(self, f"w_const{d}")) + getattr(self, f"bias{d}")  # [R, 3H]
            gi = torch.matmul(steps, getattr(self, f"w_step{d}")) + per_row  # [T, R, 3H]
            g_r, g_z, g_n = torch.split(gi, h_size, dim=-1)  # [T, R, H] each
            h = None
            states: list[torch.Tensor] = [x.new_zeros(0)] * t_len
            for t in range(t_len) if d == 0 else range(t_len - 1, -1, -1):
                if h is None:  # h = 0: no recurrent product
                    r, z = torch.sigmoid(g_r[t]), torch.sigmoid(g_z[t])
                    n = torch.tanh(g_n[t] + r * b_hn)
                    h = n - z * n
                else:
                    h_r, h_z, h_n = torch.split(torch.matmul(h, w_hh), h_size, dim=-1)
                    r, z = torch.sigmoid(g_r[t] + h_r), torch.sigmoid(g_z[t] + h_z)
                    n = torch.tanh(g_n[t] + r * (h_n + b_hn))
                    h = n + z * (h - n)
                states[t] = h
            outs.append(torch.stack(states, dim=1))
            last.append(h)
        return (outs[0] if self.directions == 1 else torch.cat(outs, dim=-1)), torch.stack(last, dim=0)


def edge_score_bound(model: STGNIT) -> float:
    """An upper bound of ``|edge embedding|`` (every channel, step and edge) of ``model``, or inf where there is none:
    with ``compensation="paper"`` the edges are ``GRU_af``'s linear read-out of GRU hidden states, which lie in (-1, 1)."""
    gru = model.GRU_af
    if not isinstance(gru, StateReadoutGRU):
        return float("inf")
    w, bias = gru.fill.weight.detach(), gru.fill.bias.detach()
    return float((w.abs().sum(dim=1) + bias.abs()).max())


def export_form(model: STGNIT) -> tuple[STGNIT, dict[str, str]]:
    """The network as it is exported: a copy of ``model`` with modules replaced by exported forms of the same
    outputs (:class:`EdgeListSTGCN` where :func:`edge_score_bound` allows it), and which forms (for the sidecar)."""
    forms = {"graph_convolution": "slots", "compensation": "as_trained", "decoder": "as_trained"}
    edge_list = isinstance(model.STGCN, ChannelledSTGCN) and edge_score_bound(model) <= UNSHIFTED_SCORE_LIMIT
    time_major = isinstance(model.GRU_vf, StateReadoutGRU) and isinstance(model.GRU_af, StateReadoutGRU)
    gru = model.BiGRU
    skip = bool(model.config.decoder_skip) and isinstance(gru, nn.GRU) and gru.num_layers == 1 and gru.batch_first and gru.bias
    if not (edge_list or time_major or skip):
        return model, forms
    model = copy.deepcopy(model)
    if skip:
        model.BiGRU = SkipInputGRU(model.BiGRU, model.config.n_de)
        forms["decoder"] = "skip_input"
    if edge_list:
        model.STGCN = EdgeListSTGCN(model.STGCN)
        forms["graph_convolution"] = "edge_list"
    if time_major:
        model.GRU_vf, model.GRU_af = TimeMajorReadoutGRU(model.GRU_vf), TimeMajorReadoutGRU(model.GRU_af)
        forms["compensation"] = "time_major"
    return model.eval(), forms


class StageModule(nn.Module):
    """One stage of ``model`` as a module of plain tensors in the order of ``names`` (for ``torch.onnx.export``)."""

    def __init__(self, model: STGNIT, stage: str, names: list[str]) -> None:
        super().__init__()
        self.model, self.stage, self.names = model, stage, names

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        values = dict(zip(self.names, tensors))
        extra = {PAIRS, ROWS, *ENCODINGS, *NEIGHBOUR_FIELDS}
        batch = batch_from_inputs({k: v for k, v in values.items() if k not in extra})
        if self.stage == "nodes":
            return self.model.encode_batch_nodes(batch)
        if self.stage == "edges":
            return (self.model.encode_batch_edges(batch, values[PAIRS]),)
        nb = Neighbours(values["edge_slot"], values["sender"], values["slot_mask"])
        return self.model.decode(batch, values["nodes"], values["hidden"], values["edges"], nb, rows=values[ROWS])


def dynamic_axes(name: str, value: np.ndarray) -> dict[int, str]:
    """Named dynamic axes of a stage tensor (``B`` scenes, ``N`` nodes, ``P`` edges, ``R`` = B * N rows, ``D`` slots)."""
    if name == PAIRS or name == "edges":
        return {0: "P"}
    if name in NEIGHBOUR_FIELDS:
        return {0: "R", 1: "D"}
    if name in ("nodes", ROWS):
        return {0: "B", 2 if name == "nodes" else 1: "N"}
    if name == "hidden":
        return {0: "B", 1: "N"}
    return {0: "B", node_axis(name): "N"}


OUTPUT_AXES = {"nodes": {0: "B", 2: "N"}, "hidden": {0: "B", 1: "N"}, "edges": {0: "P"},
               "paths": {0: "B", 3: "N"}, "logits": {0: "B", 2: "N"}}


def example_scenes(seed: int = 0, n: int = 14, t_obs: int = 8) -> tuple[list[np.ndarray], OccupancyMap]:
    """Two scenes of walkers with gaps (``[T_obs, N, 2]``) beside walls and pillars: a prediction of both
    passes, every stage called with more than one scene and node."""
    rng = np.random.default_rng(seed)
    hists = []
    for k, count in enumerate((n, n // 2 + 1)):
        start = rng.uniform(-3, 3, (count, 2)) + np.array([8.0 * k, 0.0])
        vel = rng.normal(0, 0.5, (count, 2))
        steps = np.arange(t_obs)[:, None, None] - (t_obs - 1)
        h = start[None] + steps * vel[None] * 0.4
        h[rng.random((t_obs, count)) < 0.15] = np.nan
        h[-1, : count - 1] = start[: count - 1]  # seen at t0 (one is not)
        hists.append(h)
    occ = np.zeros((200, 300), dtype=bool)
    occ[:, 140:143] = True
    for r, c in rng.integers(0, 195, (40, 2)):
        occ[r : r + 3, c : c + 3] = True
    return hists, OccupancyMap(occ, 0.1, np.array([-10.0, -10.0]))


def record_stages(model: STGNIT, predictor_config: Any) -> dict[str, dict[str, np.ndarray]]:
    """The inputs of each stage, by name, from a two-pass prediction of :func:`example_scenes`."""
    recorder = RecordingNetwork(TorchNetwork(model))
    predictor = TwoPassPredictor(recorder, predictor_config)
    hists, grid = example_scenes(t_obs=model.config.t_obs)
    nodes = ObstacleNodes(grid, predictor.config.obstacles)
    predictor.predict_many(hists, [nodes] * len(hists))
    missing = [s for s in STAGES if s not in recorder.calls]
    if missing:
        raise RuntimeError(f"the example prediction did not run the stages {missing}")
    return recorder.calls


@dataclass
class ExportResult:
    """Paths written by :func:`export_checkpoint` and the largest torch / ONNX Runtime difference on the example."""

    files: dict[str, Path]
    max_abs_diff: float


def export_checkpoint(checkpoint: Path | str, out_dir: Path | str | None = None, verify: bool = True) -> ExportResult:
    """Write the ONNX files of ``checkpoint`` (beside it, or in ``out_dir``) and check them against torch.

    Returns the files and, with ``verify``, the largest absolute difference of any stage output
    between ONNX Runtime and torch on the example inputs (a ``RuntimeError`` above 1e-4).
    """
    checkpoint = Path(checkpoint)
    network, config = load_network(checkpoint, "torch")
    model = network.model.eval()
    target = checkpoint if out_dir is None else Path(out_dir) / checkpoint.name
    files = onnx_paths(target)
    calls = record_stages(model, config)
    exported, forms = export_form(model)
    meta: dict[str, Any] = {
        "format": "stgnit-onnx-1",
        "checkpoint": checkpoint.name,
        "checkpoint_sha256": sha256(checkpoint),
        "config": config.to_dict(),
        "opset": OPSET,
        "forms": forms,
        "torch": torch.__version__,
        "stages": {},
    }
    for stage in STAGES:
        values = calls[stage]
        names = list(values)
        module = StageModule(exported, stage, names).eval()
        args = tuple(torch.from_numpy(np.ascontiguousarray(values[k])) for k in names)
        axes = {k: dynamic_axes(k, values[k]) for k in names}
        axes.update({k: OUTPUT_AXES[k] for k in OUTPUTS[stage]})
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")  # the tracer's notes on shapes read as Python numbers and the legacy exporter's
            torch.onnx.export(module, args, str(files[stage]), dynamo=False, opset_version=OPSET, input_names=names,
                              output_names=list(OUTPUTS[stage]), dynamic_axes=axes, do_constant_folding=True)
        used = graph_inputs(files[stage])  # the exporter drops inputs the stage does not read
        meta["stages"][stage] = {
            "file": files[stage].name,
            "inputs": {k: {"dtype": str(values[k].dtype), "shape": _shape(values[k].shape, axes[k])} for k in names if k in used},
            "outputs": {k: _shape(v.shape, OUTPUT_AXES[k]) for k, v in zip(OUTPUTS[stage], _torch_outputs(module, args))},
        }
    files["config"].write_text(json.dumps(meta, indent=1) + "\n")
    diff = verify_export(model, files, calls) if verify else float("nan")
    if verify and not diff <= 1e-4:
        raise RuntimeError(f"{checkpoint.name}: ONNX Runtime differs from torch by {diff:.3g} on the example")
    return ExportResult(files, diff)


def _shape(shape: tuple[int, ...], axes: dict[int, str]) -> list[int | str]:
    return [axes.get(k, int(s)) for k, s in enumerate(shape)]


def _torch_outputs(module: StageModule, args: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    with torch.no_grad():
        return module(*args)


def graph_inputs(path: Path) -> list[str]:
    """Names of the inputs of the ONNX graph at ``path``, in order."""
    import onnx

    graph = onnx.load(str(path)).graph
    init = {i.name for i in graph.initializer}
    return [i.name for i in graph.input if i.name not in init]


def verify_export(model: STGNIT, files: dict[str, Path], calls: dict[str, dict[str, np.ndarray]]) -> float:
    """Largest absolute difference between the ONNX graphs (run by ONNX Runtime) and torch on ``calls``."""
    import onnxruntime as ort

    worst = 0.0
    for stage in STAGES:
        values = calls[stage]
        sess = ort.InferenceSession(str(files[stage]), providers=["CPUExecutionProvider"])
        got = sess.run(None, {i.name: values[i.name] for i in sess.get_inputs()})
        with torch.no_grad():
            want = StageModule(model, stage, list(values))(*(torch.from_numpy(np.ascontiguousarray(v)) for v in values.values()))
        for g, w in zip(got, want):
            worst = max(worst, float(np.abs(g - w.numpy()).max()) if g.size else 0.0)
    return worst


def shipped_checkpoints(weights: Path | str | None = None) -> list[Path]:
    """Every checkpoint of the shipped weights folder (``stgnit_ros/weights/*.pt``)."""
    from stgnit_ros.weights import weights_dir

    return sorted(Path(weights or weights_dir()).glob("*.pt"))
