"""The STGN-IT network, module by module under the paper's names.

Data flow for a batch (B scenes, T = T_obs steps, N nodes, C = n_en):

1. ``phi_ne(V) * phi_noe(No)``: node embeddings ``[B, T, N, C]``;
   ``phi_ee(E) * phi_eoe(Eo)``: edge embeddings ``[P, T, C]`` for the P
   connected pairs (not padding, not self, not obstacle-obstacle).
2. ``GRU_vf`` + ``phi_vfc`` / ``GRU_af`` + ``phi_afc``: missing steps are
   compensated. The GRU runs over time; at a step that is not observed (code
   "not now") the embedding is replaced by ``phi_*c`` of the previous hidden
   state, so the gap is filled from what came before.
3. ``STGCN``: a graph convolution whose adjacency is a softmax over the learned
   scores of the compensated edge embeddings (plus a self loop), then a
   temporal convolution (kernel 7), with a residual.
4. ``TECN``: time-extrapolator CNN, time as channels (T_obs -> T_pred), 3
   layers, kernel 3 spanning features and neighbouring node rows (hence the
   DBSCAN order); the last layer is unpadded along features: ``n_en - 2 = n_de``.
5. ``BiGRU`` over the T_pred steps and a 3-layer ``MLP``: per-step displacement
   for each of K modes, summed from the position at t0.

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


class CompensatingGRU(nn.Module):
    """GRU over time that fills unobserved steps from its own previous state.

    Input ``[R, T, C]`` embeddings and ``[R, T]`` observed flags; output
    ``([R, T, C] compensated embeddings, [R, H] last hidden state)``.
    """

    def __init__(self, size: int, hidden: int) -> None:
        super().__init__()
        self.cell = nn.GRUCell(size, hidden)
        self.fill = nn.Linear(hidden, size)  # phi_vfc / phi_afc
        self.hidden = hidden

    def forward(self, emb: torch.Tensor, observed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        r, t_len, _ = emb.shape
        h = emb.new_zeros(r, self.hidden)
        outs = []
        for t in range(t_len):
            o = observed[:, t].unsqueeze(-1)
            x = o * emb[:, t] + (1.0 - o) * self.fill(h)
            h = self.cell(x, h)
            outs.append(x)
        return torch.stack(outs, dim=1), h


class STGCN(nn.Module):
    """Graph convolution with learned edge-score adjacency, then temporal conv."""

    def __init__(self, channels: int, kernel: int) -> None:
        super().__init__()
        self.score = nn.Linear(channels, 1)
        self.self_w = nn.Linear(channels, channels)
        self.nb_w = nn.Linear(channels, channels, bias=False)
        self.act = nn.PReLU()
        self.tcn = nn.Conv2d(channels, channels, (kernel, 1), padding=(kernel // 2, 0))
        self.out_act = nn.PReLU()

    def forward(
        self,
        x: torch.Tensor,
        edges: torch.Tensor,
        pairs: torch.Tensor,
    ) -> torch.Tensor:
        """x ``[B, T, N, C]``; edges ``[P, T, C]``; pairs ``[P, 3]`` (b, i, j) -> ``[B, T, N, C]``."""
        b, t_len, n, c = x.shape
        logits = x.new_full((b, t_len, n, n), float("-inf"))
        if len(pairs):
            logits[pairs[:, 0], :, pairs[:, 1], pairs[:, 2]] = self.score(edges).squeeze(-1)
        # Self loop with score 0 keeps every row finite.
        eye = torch.eye(n, dtype=torch.bool, device=x.device)
        logits = logits.masked_fill(eye, 0.0)
        adj = torch.softmax(logits, dim=-1)
        adj = adj.masked_fill(eye, 0.0)  # neighbours only; the self term has its own weights
        msg = torch.einsum("btij,btjc->btic", adj, self.nb_w(x))
        y = self.act(self.self_w(x) + msg)
        y = self.tcn(y.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return self.out_act(y + x)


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
        self.phi_ne = nn.Linear(4, c)
        self.phi_noe = nn.Linear(4, c)
        self.phi_ee = nn.Linear(4, c)
        self.phi_eoe = nn.Linear(4, c)
        self.GRU_vf = CompensatingGRU(c, cfg.gru_hidden)
        self.GRU_af = CompensatingGRU(c, cfg.gru_hidden)
        self.STGCN = STGCN(c, cfg.stgcn_kernel)
        self.TECN = TECN(cfg.t_obs, cfg.t_pred, cfg.tecn_kernel, cfg.tecn_layers)
        n_de = c - 2 * (cfg.tecn_kernel // 2)
        if n_de != cfg.n_de:
            raise ValueError(f"n_de must be n_en - 2*(tecn_kernel//2) = {n_de}, got {cfg.n_de}")
        dec_in = n_de + (cfg.gru_hidden if cfg.decoder_skip else 0)
        self.BiGRU = nn.GRU(dec_in, cfg.bigru_hidden, batch_first=True, bidirectional=True)
        h = cfg.mlp_hidden
        self.MLP = nn.Sequential(
            nn.Linear(2 * cfg.bigru_hidden, h),
            nn.PReLU(),
            nn.Linear(h, h),
            nn.PReLU(),
            nn.Linear(h, cfg.num_modes * 2),
        )

    # -- graph helpers ---------------------------------------------------
    def connected_pairs(self, batch: GraphBatch) -> torch.Tensor:
        """``[P, 3]`` (b, i, j) of the edges the network uses."""
        m = batch.node_mask
        valid = m.unsqueeze(-1) & m.unsqueeze(-2)
        n = m.shape[1]
        valid &= ~torch.eye(n, dtype=torch.bool, device=m.device)
        obst = batch.is_obstacle
        valid &= ~(obst.unsqueeze(-1) & obst.unsqueeze(-2))
        radius = self.config.edge_radius
        if radius is not None:
            pos = batch.features[..., :2]
            seen = batch.codes[..., 0] > 0
            d = torch.linalg.norm(pos.unsqueeze(-2) - pos.unsqueeze(-3), dim=-1)
            both = seen.unsqueeze(-1) & seen.unsqueeze(-2)
            near = ((d <= radius) & both).any(dim=1)
            valid &= near
        return valid.nonzero()

    def forward(self, batch: GraphBatch) -> torch.Tensor:
        """Predicted positions ``[B, K, T_pred, N, 2]`` (scene-relative)."""
        cfg = self.config
        v, no = batch.features, batch.codes
        b, t_len, n, _ = v.shape
        use_codes = cfg.use_codes
        node_emb = self.phi_ne(v) * self.phi_noe(no) if use_codes else self.phi_ne(v)
        observed = no[..., 0] if use_codes else torch.ones_like(no[..., 0])
        x, h_last = self.GRU_vf(
            node_emb.permute(0, 2, 1, 3).reshape(b * n, t_len, -1),
            observed.permute(0, 2, 1).reshape(b * n, t_len),
        )
        x = x.reshape(b, n, t_len, -1).permute(0, 2, 1, 3)
        pairs = self.connected_pairs(batch)
        bi, ii, jj = pairs[:, 0], pairs[:, 1], pairs[:, 2]
        eo = ObservationCodes.edges(no[bi, :, ii], no[bi, :, jj])  # [P, T, 4]
        e = edge_features(v[bi, :, ii], v[bi, :, jj], eo)
        edge_emb = self.phi_ee(e) * self.phi_eoe(eo) if use_codes else self.phi_ee(e)
        edge_obs = eo[..., 0] if use_codes else torch.ones_like(eo[..., 0])
        edges, _ = self.GRU_af(edge_emb, edge_obs)
        x = x * batch.node_mask[:, None, :, None]
        y = self.STGCN(x, edges, pairs) * batch.node_mask[:, None, :, None]
        z = self.TECN(y.permute(0, 1, 3, 2), batch.node_mask)  # [B, T_pred, n_de, N]
        dec = z.permute(0, 3, 1, 2).reshape(b * n, cfg.t_pred, -1)
        if cfg.decoder_skip:
            dec = torch.cat([dec, h_last.unsqueeze(1).expand(-1, cfg.t_pred, -1)], dim=-1)
        out, _ = self.BiGRU(dec)
        disp = self.MLP(out).reshape(b, n, cfg.t_pred, cfg.num_modes, 2)
        if cfg.velocity_prior:
            disp = disp + batch.last_velocity[:, :, None, None, :]
        paths = torch.cumsum(disp, dim=2) + batch.last_position[:, :, None, None, :]
        return paths.permute(0, 3, 2, 1, 4)  # [B, K, T_pred, N, 2]


def best_of_k_ade_loss(pred: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
    """Mean over scored nodes of the ADE of the best of the K modes.

    pred ``[B, K, T_pred, N, 2]``; uses ``batch.future`` and ``batch.future_mask``.
    """
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2)  # [B, K, N]
    best = err.min(dim=1).values
    mask = batch.future_mask.to(best.dtype)
    return (best * mask).sum() / mask.sum().clamp(min=1.0)
