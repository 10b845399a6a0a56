"""The STGN-IT network, module by module under the paper's names.

Data flow for a batch (B scenes, T = T_obs steps, N nodes, C = n_en):

1. ``phi_ne(V) * phi_noe(No)``: node embeddings ``[B, T, N, C]``;
   ``phi_ee(E) * phi_eoe(Eo)``: edge embeddings ``[P, T, C]`` for the P
   connected pairs (not padding, not self, not obstacle-obstacle).
2. ``GRU_vf`` + ``phi_vfc`` / ``GRU_af`` + ``phi_afc``: missing-data
   compensation, equations GRU_HDV / FC_HDV: ``Hvfc = GRU_vf(Vf)`` over every
   step, ``Vfc = phi_vfc(Hvfc)`` at every step (:class:`StateReadoutGRU`; the
   edges likewise give ``Afc``). Option ``compensation="fill"`` (our first
   version, :class:`GapFillGRU`): observed steps pass through, unobserved
   ones are filled from the previous hidden state.
3. ``STGCN``: graph convolution on the channelled adjacency
   ``Afc [T, m, m, n_en]`` (:class:`ChannelledSTGCN`): per channel ``c`` the
   message to ``i`` is ``sum_j a[t,i,j,c] (W_n Vfc[t,j] + W_e Afc[t,i,j])_c`` with
   ``a`` the softmax over ``j`` (and a self loop of logit 0) of ``Afc[t,i,j,c]``;
   then a temporal convolution (kernel 7), with a residual. Option
   ``adjacency="scalar"`` (:class:`STGCN`): one learned score per edge.
4. ``TECN``: time-extrapolator CNN, time as channels (T_obs -> T_pred), 3
   layers, kernel 3 spanning features and neighbouring node rows (hence the
   DBSCAN order); the last layer is unpadded along features: ``n_en - 2 = n_de``.
5. ``BiGRU`` over the T_pred steps and a 3-layer ``MLP``: per-step displacement
   for each of K modes, summed from the position at t0.
6. ``ModeScorer`` (our addition, ``mode_head``): a logit per mode from the
   decoder state and the mode's own (detached) displacements, trained with
   cross-entropy to the best mode, so modes come with probabilities and a rank.

7. The single guess (our addition, ``guess_mode``): one of the K modes is also trained with its
   own ADE on every sample (:func:`stgnit_loss`), so it is the path of least expected error
   (best-of-K trains each mode only where it wins); the predictor publishes it first.

Our addition (``decoder_skip``): the decoder also receives the last hidden
state of ``GRU_vf`` of its node, so the motion state reaches the decoder without
passing only through the 9-channel graph path (faster to train on a CPU budget).
Optional (``velocity_prior``): the decoded displacements are offsets from the
track's last (gap-aware) velocity, so an untrained decoder starts at constant
velocity and learns the corrections.
"""

from __future__ import annotations

import torch
from torch import nn

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.graph import GraphBatch, ObservationCodes, edge_features
from stgnit_ros.core.motion import agent_node_features, fan_paths_torch, into_frame, out_of_frame
from stgnit_ros.core.neighbours import Neighbours


class GapFillGRU(nn.Module):
    """GRU over time that fills unobserved steps from its own previous state.

    Input ``[R, T, C]`` embeddings and ``[R, T]`` observed flags; output
    ``([R, T, C] compensated embeddings, [R, H] last hidden state)``.

    With autograd on (training) this is the plain loop of :meth:`reference`.
    Without it (inference) :meth:`fast` computes the same thing (to float
    rounding) in cache-sized blocks of rows, with the first step's ``h = 0``
    folded in and, when the last hidden state is not needed (the edges), the
    last cell update skipped.
    """

    #: Rows per block in :meth:`fast`: the gate activations of a block stay in the CPU cache.
    BLOCK_ROWS = 2048

    def __init__(self, size: int, hidden: int) -> None:
        super().__init__()
        self.cell = nn.GRUCell(size, hidden)
        self.fill = nn.Linear(hidden, size)  # phi_vfc / phi_afc
        self.hidden = hidden

    def forward(self, emb: torch.Tensor, observed: torch.Tensor, need_hidden: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        if torch.is_grad_enabled() or torch.jit.is_tracing():  # training, or the ONNX export (no data-dependent branches)
            return self.reference(emb, observed)
        return self.fast(emb, observed, need_hidden)

    def reference(self, emb: torch.Tensor, observed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The straightforward loop over time (the definition; used for training)."""
        r, t_len, _ = emb.shape
        h = emb.new_zeros(r, self.hidden)
        outs = []
        for t in range(t_len):
            o = observed[:, t].unsqueeze(-1)
            x = o * emb[:, t] + (1.0 - o) * self.fill(h)
            h = self.cell(x, h)
            outs.append(x)
        return torch.stack(outs, dim=1), h

    def _first_cell(self, x: torch.Tensor) -> torch.Tensor:
        """``cell(x, 0)`` without the hidden-side matmul: ``[R, C] -> [R, H]``."""
        cell, hd = self.cell, self.hidden
        gi = torch.addmm(cell.bias_ih, x, cell.weight_ih.t())
        bh = cell.bias_hh
        r = torch.sigmoid(gi[:, :hd] + bh[:hd])
        z = torch.sigmoid(gi[:, hd : 2 * hd] + bh[hd : 2 * hd])
        n = torch.tanh(gi[:, 2 * hd :] + r * bh[2 * hd :])
        return n - z * n

    def fast(self, emb: torch.Tensor, observed: torch.Tensor, need_hidden: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Inference version of :meth:`reference`; the hidden state is None unless ``need_hidden``.

        Observed flags must be 0 or 1 (they are the codes' first entry), else :meth:`reference` runs.
        """
        r, t_len, _ = emb.shape
        seen = observed > 0
        if not bool((seen | (observed == 0)).all() & (observed[seen] == 1).all()):
            return self.reference(emb, observed)
        out = emb.transpose(0, 1).contiguous()  # [T, R, C], time-major; observed steps keep their embedding
        seen = seen.t()
        h_last = emb.new_empty(r, self.hidden) if need_hidden else None
        fill0 = self.fill.bias  # fill(h = 0)
        for lo in range(0, r, self.BLOCK_ROWS):
            hi = min(lo + self.BLOCK_ROWS, r)
            e, m = out[:, lo:hi], seen[:, lo:hi]
            complete = m.all(dim=1).tolist()  # [T] every row of the block observed at step t
            h = None
            for t in range(t_len):
                if not complete[t]:
                    e[t] = torch.where(m[t, :, None], e[t], fill0 if h is None else self.fill(h))
                if t == t_len - 1 and not need_hidden:
                    break
                h = self._first_cell(e[t]) if h is None else self.cell(e[t], h)
            if need_hidden:
                h_last[lo:hi] = h
        return out.transpose(0, 1), h_last


class StateReadoutGRU(nn.Module):
    """Equations GRU_HDV / FC_HDV: ``H = GRU(X)`` over every step, ``X_c = phi_c(H)`` at every step.

    Input ``[R, T, C]`` embeddings (``observed`` is ignored: the codes are already
    in the embedding, and every step's output is ``phi_c`` of the hidden state);
    output ``([R, T, C] compensated embeddings, [R, H'] hidden state at the last step)``,
    ``H' = hidden`` (``2 * hidden`` when bidirectional). A fused ``torch.nn.GRU``.
    """

    def __init__(self, size: int, hidden: int, bidirectional: bool = False) -> None:
        super().__init__()
        self.gru = nn.GRU(size, hidden, batch_first=True, bidirectional=bidirectional)
        self.fill = nn.Linear(hidden * (2 if bidirectional else 1), size)  # phi_vfc / phi_afc
        self.hidden = hidden * (2 if bidirectional else 1)

    def forward(
        self, emb: torch.Tensor, observed: torch.Tensor | None = None, need_hidden: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        if emb.shape[0] == 0:
            return emb.new_zeros(emb.shape), emb.new_zeros(0, self.hidden) if need_hidden else None
        h_all, _ = self.gru(emb)  # [R, T, H']
        return self.fill(h_all), (h_all[:, -1] if need_hidden else None)


def take_rows(t: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``t[index]`` for ``t [R, ...]`` and ``index [P]`` long -> ``[P, ...]``: the same values, gathered
    with ``index_select`` on the flattened rows (4-8x faster on CPU than ``t[index]`` or advanced indexing
    over a middle axis, for the few-thousand-row gathers of a tick and of training)."""
    flat = t.flatten(1) if t.dim() > 1 else t
    return flat.index_select(0, index).reshape(index.shape[0], *t.shape[1:])


def gather_slots(t: torch.Tensor, slots: torch.Tensor) -> torch.Tensor:
    """``t [R, ...]`` gathered at ``slots [S, D]`` (rows of ``t``) -> ``[S, D, ...]``."""
    return take_rows(t, slots.reshape(-1)).reshape(*slots.shape, *t.shape[1:])


def slot_softmax(score: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax weights ``[R, D, ...]`` of each row's edge scores ``score [R, D, ...]`` over its
    ``D`` slots (``mask [R, D]`` bool: which hold an edge), with a self loop of logit 0 whose
    weight is left out (the self term has its own weights). Rows without an edge get 0.

    The row maximum is taken without gradient (the softmax does not depend on it).
    """
    m = mask.reshape(*mask.shape, *([1] * (score.dim() - 2))).to(score.dtype)
    score = score * m  # empty slots score 0, which the self loop's 0 already is: the maximum is unchanged
    with torch.no_grad():
        top = torch.clamp(score.max(dim=1, keepdim=True).values, min=0.0)
    w = torch.exp(score - top) * m
    return w / (torch.exp(-top) + w.sum(dim=1, keepdim=True))


def neighbours_from_pairs(pairs: torch.Tensor, b: int, n: int) -> Neighbours:
    """:class:`core.neighbours.Neighbours` of the edges ``pairs [P, 3]`` (b, i, j; i receives from j) of
    ``b`` scenes of ``n`` nodes, as torch tensors on the pairs' device (the torch twin of
    :func:`core.neighbours.neighbour_slots`; slots of a row in pair order)."""
    p, rows, dev = pairs.shape[0], b * n, pairs.device
    row = pairs[:, 0] * n + pairs[:, 1]
    col = pairs[:, 0] * n + pairs[:, 2]
    order = torch.argsort(row, stable=True)
    r_sorted = row[order]
    deg = torch.bincount(row, minlength=rows)
    d = max(1, int(deg.max()) if p else 1)
    start = torch.cumsum(deg, 0) - deg
    k = torch.arange(p, device=dev) - start[r_sorted]
    edge_slot = torch.full((rows, d), p, dtype=torch.long, device=dev)
    sender = torch.zeros((rows, d), dtype=torch.long, device=dev)
    edge_slot[r_sorted, k] = order
    sender[r_sorted, k] = col[order]
    return Neighbours(edge_slot, sender, edge_slot < p)


def _padded_edges(edges: torch.Tensor) -> torch.Tensor:
    """``edges [P, ...]`` with a zero row appended (row ``P``: the empty slots')."""
    return torch.cat([edges, edges.new_zeros(1, *edges.shape[1:])], dim=0)


class ChannelledSTGCN(nn.Module):
    """ST-GCN on the paper's channelled adjacency ``Afc [T, m, m, n_en]``, then a temporal conv.

    ``y[t,i] = PReLU(W_s Vfc[t,i] + sum_j a[t,i,j] * m[t,i,j])`` (per channel), with
    ``a[t,i,j,c] = softmax_j(Afc[t,i,j,c])`` over the neighbours and a self loop of
    logit 0 (the self term has its own weights ``W_s``), and the message
    ``m[t,i,j] = W_n Vfc[t,j]`` (+ ``W_e Afc[t,i,j]`` with ``edge_message``: the
    relative geometry of ``j`` to ``i``). Then a temporal convolution (kernel 7)
    and a residual. The softmax and the sum run over each node's table of incoming edges
    (:class:`core.neighbours.Neighbours`, ``[B * N, D]`` slots): gathers only, in training,
    inference and the exported graph alike.
    """

    def __init__(self, channels: int, kernel: int, edge_message: bool = True) -> None:
        super().__init__()
        self.self_w = nn.Linear(channels, channels)
        self.nb_w = nn.Linear(channels, channels, bias=False)
        self.edge_w = nn.Linear(channels, channels, bias=False) if edge_message else None
        self.act = nn.PReLU()
        self.tcn = nn.Conv2d(channels, channels, (kernel, 1), padding=(kernel // 2, 0))
        self.out_act = nn.PReLU()

    def forward(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        """x ``[B, T, N, C]``; edges ``[P, T, C]`` (``Afc`` of edge p); neighbours: the ``[B * N, D]``
        tables of each node's incoming edges -> ``[B, T, N, C]``."""
        y = self.act(self.self_w(x) + self.messages(x, edges, neighbours))
        y = self.tcn(y.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return self.out_act(y + x)

    def messages(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        """``sum_j a[t,i,j,c] m[t,i,j,c]``: ``[B, T, N, C]``."""
        b, t_len, n, c = x.shape
        afc = gather_slots(_padded_edges(edges), neighbours.edge_slot)  # [R, D, T, C], 0 in empty slots
        a = slot_softmax(afc, neighbours.mask)
        sent = gather_slots(_node_rows(self.nb_w(x)), neighbours.sender)
        if self.edge_w is not None:
            sent = sent + self.edge_w(afc)
        msg = (a * sent).sum(dim=1)  # [R, T, C]
        return msg.reshape(b, n, t_len, c).permute(0, 2, 1, 3)


class ModeScorer(nn.Module):
    """Mode probabilities: ``[R, T_pred, D]`` decoder states and ``[R, K, T_pred, 2]`` displacements -> ``[R, K]`` logits.

    Each mode is scored from the node's time-averaged decoder state and the mode's
    own displacements (detached: the scorer ranks the modes, it does not shape them).
    """

    def __init__(self, state: int, t_pred: int, hidden: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(state + 2 * t_pred, hidden), nn.PReLU(), nn.Linear(hidden, 1))

    def forward(self, states: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
        r, k = disp.shape[:2]
        pooled = states.mean(dim=1)[:, None, :].expand(-1, k, -1)
        return self.net(torch.cat([pooled, disp.detach().reshape(r, k, -1)], dim=-1)).squeeze(-1)


class STGCN(nn.Module):
    """Option ``adjacency="scalar"``: graph convolution whose adjacency is a softmax of one
    learned score per edge (from its compensated embedding), then temporal conv."""

    def __init__(self, channels: int, kernel: int) -> None:
        super().__init__()
        self.score = nn.Linear(channels, 1)
        self.self_w = nn.Linear(channels, channels)
        self.nb_w = nn.Linear(channels, channels, bias=False)
        self.act = nn.PReLU()
        self.tcn = nn.Conv2d(channels, channels, (kernel, 1), padding=(kernel // 2, 0))
        self.out_act = nn.PReLU()

    def forward(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        """x ``[B, T, N, C]``; edges ``[P, T, C]``; neighbours: the ``[B * N, D]`` edge tables -> ``[B, T, N, C]``."""
        y = self.act(self.self_w(x) + self.messages(x, edges, neighbours))
        y = self.tcn(y.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return self.out_act(y + x)

    def messages(self, x: torch.Tensor, edges: torch.Tensor, neighbours: Neighbours) -> torch.Tensor:
        """Neighbour messages ``[B, T, N, C]``: softmax over each row's edge scores and a self loop of score 0, self term dropped."""
        b, t_len, n, c = x.shape
        score = gather_slots(_padded_edges(self.score(edges).squeeze(-1)), neighbours.edge_slot)  # [R, D, T]
        a = slot_softmax(score, neighbours.mask)
        sent = gather_slots(_node_rows(self.nb_w(x)), neighbours.sender)  # [R, D, T, C]
        msg = (a.unsqueeze(-1) * sent).sum(dim=1)
        return msg.reshape(b, n, t_len, c).permute(0, 2, 1, 3)


class TECN(nn.Module):
    """Time-extrapolator CNN: ``[B, T_obs, C, N] -> [B, T_pred, C - 2, N]``."""

    def __init__(self, t_obs: int, t_pred: int, kernel: int, layers: int) -> None:
        super().__init__()
        pad = kernel // 2
        self.first = nn.Conv2d(t_obs, t_pred, kernel, padding=pad)
        self.middle = nn.ModuleList(nn.Conv2d(t_pred, t_pred, kernel, padding=pad) for _ in range(layers - 2))
        self.last = nn.Conv2d(t_pred, t_pred, kernel, padding=(0, pad))
        self.acts = nn.ModuleList(nn.PReLU() for _ in range(layers - 1))

    def forward(self, x: torch.Tensor, node_mask: torch.Tensor) -> torch.Tensor:
        m = node_mask[:, None, None, :].to(x.dtype)
        y = self.acts[0](self.first(x)) * m
        for conv, act in zip(self.middle, self.acts[1:]):
            y = act(conv(y)) * m + y
        return self.last(y) * m


class STGNIT(nn.Module):
    """Spatio-temporal graph network allowing incomplete trajectory input."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or ModelConfig()
        c = cfg.n_en
        edge_hidden = cfg.edge_gru_hidden or cfg.gru_hidden
        self.phi_ne = nn.Linear(4, c)
        self.phi_noe = nn.Linear(4, c)
        self.phi_ee = nn.Linear(4, c)
        self.phi_eoe = nn.Linear(4, c)
        if cfg.compensation == "paper":
            self.GRU_vf = StateReadoutGRU(c, cfg.gru_hidden, cfg.compensation_bidirectional)
            self.GRU_af = StateReadoutGRU(c, edge_hidden, cfg.compensation_bidirectional)
        elif cfg.compensation == "fill":
            self.GRU_vf = GapFillGRU(c, cfg.gru_hidden)
            self.GRU_af = GapFillGRU(c, edge_hidden)
        else:
            raise ValueError(f"compensation must be 'paper' or 'fill', got {cfg.compensation!r}")
        if cfg.adjacency == "channelled":
            self.STGCN = ChannelledSTGCN(c, cfg.stgcn_kernel, cfg.edge_message)
        elif cfg.adjacency == "scalar":
            self.STGCN = STGCN(c, cfg.stgcn_kernel)
        else:
            raise ValueError(f"adjacency must be 'channelled' or 'scalar', got {cfg.adjacency!r}")
        self.TECN = TECN(cfg.t_obs, cfg.t_pred, cfg.tecn_kernel, cfg.tecn_layers)
        n_de = c - 2 * (cfg.tecn_kernel // 2)
        if n_de != cfg.n_de:
            raise ValueError(f"n_de must be n_en - 2*(tecn_kernel//2) = {n_de}, got {cfg.n_de}")
        dec_in = n_de + (self.GRU_vf.hidden if cfg.decoder_skip else 0)
        self.BiGRU = nn.GRU(dec_in, cfg.bigru_hidden, batch_first=True, bidirectional=True)
        h = cfg.mlp_hidden
        self.MLP = nn.Sequential(
            nn.Linear(2 * cfg.bigru_hidden, h),
            nn.PReLU(),
            nn.Linear(h, h),
            nn.PReLU(),
            nn.Linear(h, cfg.num_modes * 2),
        )
        self.ModeScorer = ModeScorer(2 * cfg.bigru_hidden, cfg.t_pred) if cfg.mode_head else None
        if cfg.anchors:
            # Anchored modes: the MLP decodes residuals, zero at initialisation (the network is the fitted fan).
            nn.init.zeros_(self.MLP[-1].weight)
            nn.init.zeros_(self.MLP[-1].bias)
            angles = torch.tensor(cfg.anchor_angles(), dtype=torch.float32)
            if cfg.anchor_learned:
                self.anchor_angles = nn.Parameter(angles)
            else:
                self.register_buffer("anchor_angles", angles, persistent=False)
        if cfg.guess_mode is not None and not 0 <= cfg.guess_mode < cfg.num_modes:
            raise ValueError(f"guess_mode must be a mode index in [0, {cfg.num_modes}), got {cfg.guess_mode}")

    # -- graph helpers ---------------------------------------------------
    def connected_pairs(self, batch: GraphBatch) -> torch.Tensor:
        """``[P, 3]`` (b, i, j) of the edges the network uses (radius: the model's ``edge_radius``)."""
        cfg = self.config
        return connected_pairs(batch, cfg.edge_radius, cfg.obstacle_edge_radius, cfg.edge_radius_min_pedestrians, cfg.use_codes)

    # -- stages (forward = encode_nodes -> encode_edges -> decode) --------
    def encode_nodes(self, features: torch.Tensor, codes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Node embeddings compensated by ``GRU_vf``: ``[R, T, 4]`` features and codes of R nodes ->
        ``([R, T, C], [R, H] last hidden state)``. Each node on its own (no neighbour enters)."""
        use_codes = self.config.use_codes
        emb = self.phi_ne(features) * self.phi_noe(codes) if use_codes else self.phi_ne(features)
        observed = codes[..., 0] if use_codes else torch.ones_like(codes[..., 0])
        return self.GRU_vf(emb, observed)

    def encode_all_nodes(self, features: torch.Tensor, codes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`encode_nodes` of every node of ``[B, T, N, 4]`` features and codes -> ``([B, T, N, C], [B, N, H])``."""
        b, t_len, n, _ = features.shape
        x, h_last = self.encode_nodes(_node_rows(features), _node_rows(codes))
        return x.reshape(b, n, t_len, -1).permute(0, 2, 1, 3), h_last.reshape(b, n, -1)

    def node_inputs(self, batch: GraphBatch) -> torch.Tensor:
        """``[B, T, N, 4]`` node features as the encoders see them: ``batch.features`` (scene frame), or with
        ``agent_frame`` each node's own frame (:func:`core.motion.agent_node_features`)."""
        if not self.config.agent_frame:
            return batch.features
        units = self.frame_units(batch.fit_velocity)
        scale = units[:, None, :, None] if isinstance(units, torch.Tensor) else units
        return agent_node_features(batch.features, batch.codes[..., 0] > 0, batch.fit_position, batch.heading, scale)

    def frame_units(self, fit_velocity: torch.Tensor) -> torch.Tensor | float:
        """Metres of one agent-frame unit per node: ``agent_scale``, or with ``agent_speed_cap`` a ``[B, N]`` (or
        ``[R]``) tensor ``agent_scale * max(1, |fit_velocity| / agent_speed_cap)`` of the fitted displacements
        per step ``fit_velocity [B, N, 2]`` (``[R, 2]``)."""
        cfg = self.config
        if cfg.agent_speed_cap is None:
            return cfg.agent_scale
        speed = torch.sqrt((fit_velocity * fit_velocity).sum(dim=-1))
        return cfg.agent_scale * torch.clamp(speed / cfg.agent_speed_cap, min=1.0)

    def encode_edges(
        self, features: torch.Tensor, codes: torch.Tensor, pairs: torch.Tensor, heading: torch.Tensor | None = None,
        fit_velocity: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Edge embeddings compensated by ``GRU_af``: features/codes ``[B, T, N, 4]``, pairs ``[P, 3]`` -> ``[P, T, C]``.

        Each pair on its own (its two nodes only), so edges can be computed in
        any grouping and reused. ``features`` are in the scene frame (``batch.features``); with
        ``agent_frame``, ``heading [B, N, 2]`` (``batch.heading``) turns each edge's relative
        geometry into its receiver's frame (divided by the receiver's unit, :meth:`frame_units` of
        ``fit_velocity [B, N, 2]``, needed with ``agent_speed_cap``).
        """
        n = features.shape[2]
        src, dst = pairs[:, 0] * n + pairs[:, 1], pairs[:, 0] * n + pairs[:, 2]  # flat node rows of i and j
        feat_rows, code_rows = _node_rows(features), _node_rows(codes)  # [B * N, T, 4]
        eo = ObservationCodes.edges(take_rows(code_rows, src), take_rows(code_rows, dst))  # [P, T, 4]
        use_codes = self.config.use_codes
        # Without codes the edge features are not masked either: a gap is a plain zero pad.
        e = edge_features(take_rows(feat_rows, src), take_rows(feat_rows, dst), eo if use_codes else torch.ones_like(eo))
        if self.config.agent_frame:
            h = take_rows(heading.reshape(-1, 2), src)[:, None]  # [P, 1, 2] the receiver's heading
            units = self.frame_units(fit_velocity)
            if isinstance(units, torch.Tensor):  # [P, 1, 1] the receiver's unit
                units = take_rows(units.reshape(-1, 1), src)[:, None]
            e = torch.cat([into_frame(e[..., :2], h), into_frame(e[..., 2:4], h)], dim=-1) / units
        edge_emb = self.phi_ee(e) * self.phi_eoe(eo) if use_codes else self.phi_ee(e)
        edge_obs = eo[..., 0] if use_codes else torch.ones_like(eo[..., 0])
        edges, _ = self.GRU_af(edge_emb, edge_obs, need_hidden=False)
        return edges

    def decode(
        self,
        batch: GraphBatch,
        x: torch.Tensor,
        h_last: torch.Tensor,
        edges: torch.Tensor,
        neighbours: Neighbours,
        rows: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """ST-GCN, TECN, decoder and mode scorer.

        Args:
            batch: the scenes (node order as the network sees it).
            x: ``[B, T, N, C]`` node embeddings from :meth:`encode_nodes`, same order.
            h_last: ``[B, N, H]`` last ``GRU_vf`` hidden states, same order.
            edges: ``[P, T, C]`` from :meth:`encode_edges`; neighbours: each node's incoming edges (rows of
                ``edges``) in this node order (:func:`neighbours_from_pairs`, :func:`core.neighbours.neighbour_slots`).
            rows: ``[B, N]`` bool, the nodes to decode (the decoder is per node); others are 0. None = all.

        Returns:
            ``([B, K, T_pred, N, 2]`` predicted positions (scene-relative), ``[B, K, N]`` mode logits
            (0 without a mode head)).
        """
        cfg = self.config
        b, _, n, _ = x.shape
        k = cfg.num_modes
        x = x * batch.node_mask[:, None, :, None]
        y = self.STGCN(x, edges, neighbours) * batch.node_mask[:, None, :, None]
        z = self.TECN(y.permute(0, 1, 3, 2), batch.node_mask)  # [B, T_pred, n_de, N]
        dec = z.permute(0, 3, 1, 2).reshape(b * n, cfg.t_pred, -1)
        h = h_last.reshape(b * n, -1)
        # Without codes there is no gap-aware velocity: the t0 velocity of the zero-padded features.
        vel = batch.last_velocity if cfg.use_codes else batch.features[:, -1, :, 2:4]
        last_vel = vel.reshape(b * n, 2)
        last_pos = batch.last_position.reshape(b * n, 2)
        motion = cfg.agent_frame or cfg.anchors
        if motion:  # [R, 2] the fitted motion and frame of each node
            fit_pos, fit_vel, heading = (getattr(batch, key).reshape(b * n, 2) for key in ("fit_position", "fit_velocity", "heading"))
            turn, lag = batch.fit_turn.reshape(-1), batch.fit_lag.reshape(-1)
        if rows is not None:
            sel = rows.reshape(-1)
            dec, h, last_vel, last_pos = dec[sel], h[sel], last_vel[sel], last_pos[sel]
            if motion:
                fit_pos, fit_vel, heading, turn, lag = fit_pos[sel], fit_vel[sel], heading[sel], turn[sel], lag[sel]
        if cfg.decoder_skip:
            dec = torch.cat([dec, h.unsqueeze(1).expand(-1, cfg.t_pred, -1)], dim=-1)
        out, _ = self.BiGRU(dec)
        disp = self.MLP(out).reshape(-1, cfg.t_pred, k, 2)
        if motion:
            paths, disp = self._motion_paths(disp, last_pos, last_vel, fit_pos, fit_vel, heading, turn, lag)
        elif cfg.velocity_prior:
            disp = disp + last_vel[:, None, None, :]
        if self.ModeScorer is not None:
            logits = self.ModeScorer(out, disp.permute(0, 2, 1, 3))  # [R, K]
        else:
            logits = disp.new_zeros(disp.shape[0], k)
        if not motion:
            paths = torch.cumsum(disp, dim=1) + last_pos[:, None, None, :]  # [R, T_pred, K, 2]
        if rows is not None:
            full = paths.new_zeros(b * n, cfg.t_pred, k, 2)
            full[sel] = paths
            paths = full
            full_logits = logits.new_zeros(b * n, k)
            full_logits[sel] = logits
            logits = full_logits
        paths = paths.reshape(b, n, cfg.t_pred, k, 2).permute(0, 3, 2, 1, 4)  # [B, K, T_pred, N, 2]
        return paths, logits.reshape(b, n, k).permute(0, 2, 1)

    def _motion_paths(
        self, disp: torch.Tensor, last_pos: torch.Tensor, last_vel: torch.Tensor, fit_pos: torch.Tensor, fit_vel: torch.Tensor,
        heading: torch.Tensor, turn: torch.Tensor, lag: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Paths of :meth:`decode` with ``agent_frame`` and/or ``anchors``.

        ``disp [R, T_pred, K, 2]`` the MLP's output (agent-frame units with ``agent_frame``, rotated back
        and scaled here); the other arguments ``[R, 2]`` / ``[R]`` per decoded node. With ``anchors`` the
        paths are the fitted fan (:func:`core.motion.fan_paths_torch`, from the fitted t0 position) plus the
        summed residuals, else the summed displacements (+ the last velocity with ``velocity_prior``) from
        the t0 position; with ``anchors`` and not ``anchor_lead`` the lead mode the latter, the others the
        former. Returns ``([R, T_pred, K, 2]`` paths, ``[R, T_pred, K, 2]`` their per-step
        displacements as the mode scorer reads them: in the agent frame with ``agent_frame``).
        """
        cfg = self.config
        hd = heading[:, None, None, :]
        units = self.frame_units(fit_vel)
        if isinstance(units, torch.Tensor):
            units = units[:, None, None, None]  # [R, 1, 1, 1]
        if cfg.agent_frame:
            disp = out_of_frame(disp, hd) * units
        k = disp.shape[2]
        if cfg.anchors:
            turning = (turn, lag) if cfg.anchor_turn else (None, None)
            fan = fan_paths_torch(fit_pos, fit_vel, self.anchor_angles.to(disp.dtype), cfg.t_pred, *turning)
            anchored = fan + torch.cumsum(disp, dim=1)
            start = fit_pos[:, None, None, :].expand(-1, 1, k, -1)
        if not cfg.anchors or not cfg.anchor_lead:
            plain = disp + last_vel[:, None, None, :] if cfg.velocity_prior else disp
            plain = torch.cumsum(plain, dim=1) + last_pos[:, None, None, :]
            plain_start = last_pos[:, None, None, :].expand(-1, 1, k, -1)
        if not cfg.anchors:
            paths, start = plain, plain_start
        elif not cfg.anchor_lead:  # the lead mode unanchored, the others on the fan
            lead = torch.zeros(k, dtype=torch.bool, device=disp.device)
            lead[cfg.lead_mode] = True
            paths = torch.where(lead[None, None, :, None], plain, anchored)
            start = torch.where(lead[None, None, :, None], plain_start, start)
        else:
            paths = anchored
        full = torch.cat([start, paths], dim=1)
        steps = full[:, 1:] - full[:, :-1]  # torch.diff with the start prepended (no ONNX op for diff)
        if cfg.agent_frame:
            steps = into_frame(steps, hd) / units
        return paths, steps

    def forward(self, batch: GraphBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """Predicted positions ``[B, K, T_pred, N, 2]`` (scene-relative) and mode logits ``[B, K, N]``."""
        x, h_last = self.encode_batch_nodes(batch)
        pairs = self.connected_pairs(batch)
        edges = self.encode_batch_edges(batch, pairs)
        b, n = batch.node_mask.shape
        return self.decode(batch, x, h_last, edges, neighbours_from_pairs(pairs, b, n))

    # -- the stages on a whole batch (the predictor, training and the ONNX export call these) --
    def encode_batch_nodes(self, batch: GraphBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """Every node of ``batch`` encoded: ``([B, T, N, C]`` embeddings, ``[B, N, H]`` last hidden states)."""
        return self.encode_all_nodes(self.node_inputs(batch), batch.codes)

    def encode_batch_edges(self, batch: GraphBatch, pairs: torch.Tensor) -> torch.Tensor:
        """The edges ``pairs [P, 3]`` (b, i, j) of ``batch`` encoded: ``[P, T, C]``."""
        return self.encode_edges(batch.features, batch.codes, pairs, batch.heading, batch.fit_velocity)


def _node_rows(t: torch.Tensor) -> torch.Tensor:
    """``[B, T, N, D] -> [B * N, T, D]`` (one row per node)."""
    b, t_len, n, d = t.shape
    return t.permute(0, 2, 1, 3).reshape(b * n, t_len, d)


def connected_pairs(
    batch: GraphBatch, radius: float | None, obstacle_radius: float | None = None, min_pedestrians: int = 0, use_codes: bool = True
) -> torch.Tensor:
    """``[P, 3]`` (b, i, j), lexicographic, of the edges: real nodes, not self, not obstacle-obstacle,
    and, with ``radius`` (metres), within it at some step where both are observed (None = all).
    ``obstacle_radius`` does the same for pedestrian-obstacle pairs (None = ``radius``). The radii
    apply only to scenes with at least ``min_pedestrians`` pedestrians (the others are fully connected).
    Without ``use_codes`` (the ablation) no observation state is used here either: every step counts,
    a gap being its zero-padded position."""
    m = batch.node_mask
    n = m.shape[1]
    idx = torch.arange(n, device=m.device)
    obst = batch.is_obstacle
    with_obstacle = obst.unsqueeze(-1) | obst.unsqueeze(-2)  # [B, N, N]
    valid = m.unsqueeze(-1) & m.unsqueeze(-2) & (idx[:, None] != idx[None, :]) & ~(obst.unsqueeze(-1) & obst.unsqueeze(-2))
    if obstacle_radius is None:
        obstacle_radius = radius
    if radius is not None or obstacle_radius is not None:
        pos = batch.features[..., :2]
        seen = batch.codes[..., 0] > 0 if use_codes else batch.node_mask[:, None, :].expand(-1, pos.shape[1], -1)
        b, t_len = pos.shape[:2]
        flat = pos.reshape(b * t_len, n, 2)
        d = torch.cdist(flat, flat, compute_mode="donot_use_mm_for_euclid_dist").reshape(b, t_len, n, n)  # [B, T, N, N]
        inf = float("inf")
        limit = torch.where(with_obstacle, inf if obstacle_radius is None else obstacle_radius, inf if radius is None else radius)
        if min_pedestrians > 0:
            crowded = (m & ~obst).sum(dim=1) >= min_pedestrians  # [B]
            limit = torch.where(crowded[:, None, None], limit, inf)
        both = seen.unsqueeze(-1) & seen.unsqueeze(-2)
        near = ((d <= limit.unsqueeze(1)) & both).any(dim=1) | torch.isinf(limit)  # no limit: every pair, seen together or not
        valid = valid & near
    return valid.nonzero()


def best_of_k_ade_loss(pred: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
    """Mean over scored nodes of the ADE of the best of the K modes.

    pred ``[B, K, T_pred, N, 2]``; uses ``batch.future`` and ``batch.future_mask``.
    """
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2)  # [B, K, N]
    best = err.min(dim=1).values
    mask = batch.future_mask.to(best.dtype)
    return (best * mask).sum() / mask.sum().clamp(min=1.0)


def best_mode(pred: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
    """``[B, N]`` index of the mode with the lowest ADE (pred ``[B, K, T_pred, N, 2]``)."""
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2)  # [B, K, N]
    return err.argmin(dim=1)


def obstacle_penetration(
    paths: torch.Tensor, batch: GraphBatch, radius: float, substeps: int = 1, nodes: torch.Tensor | None = None
) -> torch.Tensor:
    """How far paths come inside ``radius`` of the scene's static obstacle nodes: ``[B, K, N]``.

    ``paths [B, K, T_pred, N, 2]`` (scene-relative, as ``batch.future``) start at
    ``batch.last_position [B, N, 2]``; each step's segment is sampled at ``substeps`` points (its
    end included), so a path that hops over a thin wall between two steps is caught too. For each
    sampled point ``p`` and obstacle node ``o`` (``batch.is_obstacle``, positions at the last history
    step) the penalty is ``relu(radius - |p - o|)``, summed over the points and the obstacle nodes.
    ``nodes [B, N]`` bool: the nodes to compute (default: the predicted ones); 0 elsewhere and in
    scenes without obstacle nodes. Differentiable in ``paths``.
    """
    b, k, t_pred, n, _ = paths.shape
    out = paths.new_zeros(b, n, k)
    obst = batch.is_obstacle & batch.node_mask  # [B, N]
    per_scene = obst.sum(dim=1)
    rows = ((batch.predict if nodes is None else nodes) & (per_scene > 0)[:, None]).nonzero()  # [R, 2]: (scene, node)
    if len(rows) == 0:
        return out.permute(0, 2, 1)
    m = int(per_scene.max())
    # The obstacle nodes of each scene compacted into the first m slots: [B, M, 2], [B, M]
    order = torch.argsort((~obst).to(torch.int8), dim=1, stable=True)[:, :m]
    obst_pos = torch.take_along_dim(batch.features[:, -1, :, :2], order[..., None], dim=1)
    obst_ok = torch.take_along_dim(obst, order, dim=1)
    sb, sn = rows[:, 0], rows[:, 1]
    own = paths[sb, :, :, sn]  # [R, K, T_pred, 2]
    start = batch.last_position[sb, sn][:, None, None].expand(-1, k, 1, 2)
    full = torch.cat([start, own], dim=2)  # [R, K, T_pred + 1, 2]
    frac = torch.arange(1, substeps + 1, dtype=paths.dtype, device=paths.device) / substeps  # [S]
    seg = full[:, :, :-1, None] + frac[:, None] * (full[:, :, 1:, None] - full[:, :, :-1, None])  # [R, K, T, S, 2]
    pts = seg.reshape(len(rows), k * t_pred * substeps, 2)
    d = torch.linalg.norm(pts[:, :, None] - obst_pos[sb][:, None], dim=-1)  # [R, P, M]
    depth = torch.relu(radius - d) * obst_ok[sb][:, None].to(d.dtype)
    out = out.index_put((sb, sn), depth.sum(dim=-1).reshape(len(rows), k, -1).sum(dim=-1))
    return out.permute(0, 2, 1)


def stgnit_loss(
    pred: torch.Tensor, logits: torch.Tensor, batch: GraphBatch, mode_weight: float, normaliser: float | None = None,
    expected_weight: float = 0.0, expected_detach: bool = False, guess_mode: int | None = None,
    guess_weight: float = 1.0, obstacle_weight: float = 0.0, obstacle_radius: float = ModelConfig.obstacle_loss_radius,
    obstacle_substeps: int = ModelConfig.obstacle_loss_substeps, winner: str = "ade",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Training loss: best-of-K ADE + ``mode_weight`` x cross-entropy of the mode logits to the best
    mode (+ ``expected_weight`` x the expected ADE under the mode probabilities, our option)
    (+ ``guess_weight`` x the ADE of mode ``guess_mode``, the single guess, on every scored node; it
    also takes part in best-of-K and in the cross-entropy like any mode).

    pred ``[B, K, T_pred, N, 2]``, logits ``[B, K, N]``. Every term is a sum over the scored
    nodes divided by ``normaliser`` (default: their count), so data-parallel ranks can divide
    by the global count and stay in step with one process on the whole batch.
    The expected ADE ``sum_k softmax(logits)_k * ADE_k`` trains the likely modes to be accurate
    on their own (the top mode is what a planner with ``num_modes: 1`` gets); best-of-K alone
    trains only the best mode of each sample. ``expected_detach``: the probabilities in that
    term carry no gradient (it shapes the paths, not the mode head).
    ``obstacle_weight`` > 0 (our option): + that weight x the mean over the K modes of
    :func:`obstacle_penetration` (``obstacle_radius``, ``obstacle_substeps``), on the scored nodes
    whose ground-truth future keeps the clearance (annotations that graze a wall do not pull the
    paths into it).
    ``winner`` (``ModelConfig.winner``): the mode that best-of-K trains and the cross-entropy targets is the
    one of least ADE (``"ade"``) or of least ADE + FDE (``"ade_fde"``); either way its ADE is the term.
    Returns the loss and its parts (per scored node, for logging).
    """
    dist = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1)  # [B, K, T_pred, N]
    err = dist.mean(dim=2)  # [B, K, N]
    if winner == "ade":
        best = err.min(dim=1)
    elif winner == "ade_fde":
        idx = (err + dist[:, :, -1]).argmin(dim=1)  # [B, N]
        best = torch.return_types.min((torch.take_along_dim(err, idx[:, None], dim=1)[:, 0], idx))
    else:
        raise ValueError(f"winner must be 'ade' or 'ade_fde', got {winner!r}")
    mask = batch.future_mask.to(err.dtype)
    count = float(mask.sum())
    norm = normaliser if normaliser is not None else max(count, 1.0)
    per_node = max(count, 1.0)
    ade = (best.values * mask).sum() / norm
    ce = torch.nn.functional.cross_entropy(logits, best.indices.detach(), reduction="none")  # [B, N]
    ce = (ce * mask).sum() / norm
    loss = ade + mode_weight * ce if mode_weight > 0 else ade
    parts = {"ade": float(ade.detach()) * norm / per_node, "ce": float(ce.detach()) * norm / per_node}
    if guess_mode is not None:
        guess = (err[:, guess_mode] * mask).sum() / norm
        loss = loss + guess_weight * guess
        parts["guess_ade"] = float(guess.detach()) * norm / per_node
    if expected_weight > 0:
        prob = torch.softmax(logits.detach() if expected_detach else logits, dim=1)  # [B, K, N]
        expected = ((prob * err).sum(dim=1) * mask).sum() / norm
        loss = loss + expected_weight * expected
        parts["expected_ade"] = float(expected.detach()) * norm / per_node
    if obstacle_weight > 0:
        scored = batch.future_mask.bool()
        with torch.no_grad():
            gt = obstacle_penetration(batch.future.unsqueeze(1), batch, obstacle_radius, obstacle_substeps, scored)[:, 0]
        clear = scored & (gt == 0)  # [B, N]
        pen = obstacle_penetration(pred, batch, obstacle_radius, obstacle_substeps, clear)  # [B, K, N]
        obstacle = pen.mean(dim=1).sum() / norm
        loss = loss + obstacle_weight * obstacle
        parts["obstacle"] = float(obstacle.detach()) * norm / per_node
    return loss, parts
