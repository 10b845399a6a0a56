"""Configuration: one dataclass per concern.

Defaults are the paper's values where it gives them, and our additions off: they are not the shipped
models' settings. The shipped models' recipes, every setting included, are ``config/train/*.yaml``
(``learn/recipe.py``); each checkpoint stores its settings and its recipe. The node's parameters are
``core/service_config.py`` (``config/predictor.yaml``); ``core/overrides.py`` names the few that set a
checkpoint's setting.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

#: One grid step in seconds (2.5 Hz).
STEP_S = 0.4
#: History steps (3.2 s).
T_OBS = 8
#: Future steps (4.8 s).
T_PRED = 12
#: A track is predicted when observed at t0 and at this many of the T_OBS steps.
MIN_OBSERVED = 3


@dataclass
class ModelConfig:
    """The STGN-IT network: the paper's sizes, our additions off (the shipped settings: ``config/train/default.yaml``)."""

    t_obs: int = T_OBS
    t_pred: int = T_PRED
    n_en: int = 9  # embedding size of features and codes
    n_de: int = 7  # output size of the time-extrapolator CNN
    gru_hidden: int = 64  # GRU_vf / GRU_af hidden size
    #: Option: ``GRU_af``'s hidden size when not ``gru_hidden`` (None). The edge GRU runs once per edge and step,
    #: and is most of the node's network time (docs/speed.md); a smaller one is a lighter edge encoder.
    edge_gru_hidden: int | None = None
    bigru_hidden: int = 64  # decoder Bi-GRU hidden size
    mlp_hidden: int = 64  # decoder MLP width (3 layers)
    stgcn_kernel: int = 7  # temporal kernel of the ST-GCN
    tecn_kernel: int = 3  # kernel of the time-extrapolator CNN
    tecn_layers: int = 3
    num_modes: int = 3
    #: Ablation "without observation codes" sets False: no codes in the embeddings, no ``Eo``
    #: masking of edge features, no gap-aware last velocity (gaps are plain zero pads).
    use_codes: bool = True
    #: Missing-data compensation: "paper" = equations GRU_HDV/FC_HDV (the GRU runs over every
    #: step and ``phi_*c`` of its hidden state is the output at every step); "fill" = our
    #: first version (observed steps pass through, only unobserved ones are filled).
    compensation: str = "paper"
    #: Option: the compensation GRUs are bidirectional (the paper's text also says BiGRU).
    compensation_bidirectional: bool = False
    #: ST-GCN adjacency: "channelled" = the paper's ``Afc [T, m, m, n_en]`` (a weight per
    #: channel, from the compensated edge embedding); "scalar" = one learned score per edge.
    adjacency: str = "channelled"
    #: Our addition: the message of edge (i, j) also carries ``W_e Afc[t, i, j]`` (the relative
    #: geometry), so a pedestrian learns where an obstacle is, not only how much it matters.
    edge_message: bool = True
    #: Our addition: a head that scores the K modes (cross-entropy to the best mode); modes are
    #: returned sorted by probability. False = unranked modes.
    mode_head: bool = True
    #: Weight of the mode-scoring cross-entropy next to the best-of-K ADE.
    mode_loss_weight: float = 0.5
    #: Our option: weight of the expected ADE under the mode probabilities (0 = off, the
    #: paper's best-of-K loss and the mode cross-entropy only). See ``core.model.stgnit_loss``.
    expected_ade_weight: float = 0.0
    #: With ``expected_ade_weight``: the probabilities weighting the term are detached, so it
    #: trains the paths only (the mode head learns from its cross-entropy alone).
    expected_ade_detach: bool = False
    #: Our addition, the single guess: mode ``guess_mode`` of the K is trained with its own ADE on
    #: every scored pedestrian as well as in best-of-K (best-of-K alone trains each mode only where
    #: it is the best), so it is the path of least expected error; it is published first, the other
    #: modes after it by probability. None = off (the paper's loss; modes in probability order).
    guess_mode: int | None = None
    #: Weight of the single guess's own ADE in the training loss.
    guess_loss_weight: float = 1.0
    #: Our option, obstacles that are learnt: weight of a penalty on predicted points (and points
    #: along each step's segment) closer than ``obstacle_loss_radius`` to a static obstacle node of the
    #: scene (``core.model.obstacle_penetration``), on the pedestrians whose ground truth keeps that
    #: clearance; 0 = off (the paper's loss). The paths a planner reads should not enter walls.
    obstacle_loss_weight: float = 0.0
    #: Clearance (metres) from an obstacle node (a pooled occupied cell's centroid) below which a point is penalised.
    obstacle_loss_radius: float = 0.25
    #: Points per predicted step checked by the penalty (on the segment from the step before; 1 = the step only).
    obstacle_loss_substeps: int = 3
    #: Our addition: the decoder also sees GRU_vf's last hidden state (see core/model.py).
    decoder_skip: bool = True
    #: Our option: displacements are decoded as offsets from the last velocity (see core/model.py).
    velocity_prior: bool = False
    #: Pairs farther apart than this (metres, at every common step) get no edge.
    #: None = fully connected as in the paper.
    edge_radius: float | None = None
    #: The same for pairs of a pedestrian and a static obstacle node (None = ``edge_radius``).
    #: Our option for speed: an obstacle cell matters to the people near it (docs/speed.md).
    obstacle_edge_radius: float | None = None
    #: The radii apply to scenes with at least this many pedestrians; smaller scenes stay
    #: fully connected (cheap, and what the models were trained on). 0 = every scene.
    edge_radius_min_pedestrians: int = 0
    #: Our option, agent-centric inputs and outputs: each pedestrian's node features in its own frame
    #: (origin its fitted t0 position, x along its fitted heading: ``core/motion.py``, divided by
    #: ``agent_scale``), edge features (the neighbour's and the obstacle's relative geometry) rotated into
    #: the receiver's frame, displacements decoded in that frame and rotated back. False: metres around
    #: the scene origin in world orientation.
    agent_frame: bool = False
    #: Metres of one unit of the agent frame (about a step's typical displacement).
    agent_scale: float = 0.5
    #: Our option, speed-normalised agent frames (with ``agent_frame``): a pedestrian whose fitted displacement
    #: per step exceeds this (metres per step; 0.5 = 1.25 m/s at 2.5 Hz) gets a unit of ``agent_scale`` times
    #: its fitted speed over this, so a runner's features, its edges and its decoded displacements look like
    #: those of a walker at this speed (runners are rare in the training data and were slowed down). Slower
    #: pedestrians and obstacle nodes keep ``agent_scale``. None: every node ``agent_scale``.
    agent_speed_cap: float | None = None
    #: Our option, smoothed histories (:mod:`core.smoothing`): each track's observed positions replaced by their
    #: constant-velocity Kalman / RTS estimates, with the track's own jitter (from the anti-correlation of its
    #: second differences, less ``smooth_deadband``) as measurement noise, before both passes and the stop layer, so
    #: that tracker jitter is not read as velocity. A track without jitter is unchanged (to 1 mm). Set in a recipe's
    #: model section, training sees the smoothed histories too (``data/samples.py``); in its ``run_time`` section only
    #: the shipped checkpoint smooths (``learn/recipe.py``).
    smooth_history: bool = False
    #: The smoother's random acceleration, metres per step^2 (larger: follows the measurements more closely).
    smooth_accel: float = 0.03
    #: The smoother's dead band, metres: jitter estimates up to this are not smoothed.
    smooth_deadband: float = 0.0
    #: Our option, anchored modes: mode k starts from the fitted motion turned by ``anchor_angles()[k]``
    #: (the single guess, or mode 0, straight on; the others +-``anchor_angle_deg``) and the network decodes
    #: residual displacements (zero at initialisation: an untrained network is the fitted fan).
    anchors: bool = False
    #: Fan angle of the anchors, degrees (as CVM-3's, fitted on a training split).
    anchor_angle_deg: float = 16.0
    #: The anchors' angles are parameters trained with the network (starting at the fan).
    anchor_learned: bool = False
    #: The anchors follow the fitted turn rate (constant turn rate instead of constant velocity).
    anchor_turn: bool = False
    #: With ``anchors``: the lead mode (``guess_mode``, else 0) is anchored too. False: only the other modes start
    #: from the fitted fan; the lead mode decodes from the t0 position (and the last velocity with
    #: ``velocity_prior``) as without anchors.
    anchor_lead: bool = True
    #: Which mode is the best one in the best-of-K loss and the mode cross-entropy: "ade", or "ade_fde"
    #: (smallest ADE + FDE).
    winner: str = "ade"

    @property
    def lead_mode(self) -> int:
        """The mode published first when it is not the most likely: ``guess_mode``, else 0."""
        return self.guess_mode if self.guess_mode is not None else 0

    def anchor_angles(self) -> list[float]:
        """Radians of each mode's anchor: 0 for the lead mode (:attr:`lead_mode`), then +-a, +-2a, ..."""
        lead = self.lead_mode
        a = math.radians(self.anchor_angle_deg)
        others = [a * (1 + i // 2) * (1 if i % 2 == 0 else -1) for i in range(self.num_modes - 1)]
        return others[:lead] + [0.0] + others[lead:]


@dataclass
class OrderingConfig:
    """DBSCAN node ordering.

    The paper gives "ad=1, fd=1" without defining them. Our reading (see
    docs/design-choices.md): DBSCAN runs on ``[x, y, fd*dx, fd*dy]`` of each node
    at its last observed step (dx, dy: displacement per step, metres) with
    ``eps = ad`` metres and ``min_samples = 1``: people within about 1 m who also
    move alike end up in one cluster, and so next to each other in the matrices.
    Defaults: the paper's ``ad = fd = 1``; the shipped models use ``fd = 0`` (``config/train/default.yaml``).
    """

    enabled: bool = True
    ad: float = 1.0
    fd: float = 1.0
    #: With ``enabled`` False: True = nodes in an arbitrary (shuffled, seeded by the scene)
    #: order, the paper's "w/o clustering"; False = sorted by position (x, then y), no clusters.
    shuffle: bool = False


@dataclass
class ObstacleConfig:
    """Static obstacle nodes from an occupancy grid (second pass)."""

    enabled: bool = True
    #: Pooled cells within this distance (m) of a first-pass point become nodes (the paper's ``od``).
    obstacle_distance: float = 0.8
    #: Cap on the nodes, nearest first, so cost stays bounded.
    max_obstacle_nodes: int = 48
    cell_size: float = 0.4  # occupied cells are pooled to this size first
    #: Our addition (core/stopping.py): after the second pass, a predicted path that would enter an
    #: occupied cell stops before it (a planner is never told that a person walks through a wall).
    stop_at_obstacles: bool = True


@dataclass
class TrainConfig:
    """Training settings: the paper's lr 0.001, batch 16 and 200 epochs, the rest neutral or off.

    Not the shipped recipe: that is ``config/train/*.yaml`` (wall-clock budgets, stages, moving average, ...).
    """

    lr: float = 1e-3
    lr_min_ratio: float = 0.05  # cosine decay to this share of lr over `epochs` (or over max_minutes)
    #: "epochs": the cosine decay spans ``epochs``; "time": it spans ``max_minutes`` of training
    #: (a wall-clock budget on a CPU ends with a decayed rate whatever the epoch count).
    lr_schedule: str = "epochs"
    batch_size: int = 16
    epochs: int = 200
    max_minutes: float = 30.0  # wall-clock budget; the best validation checkpoint is kept
    max_steps_per_epoch: int | None = None
    seed: int = 0
    threads: int = 2
    device: str = "cpu"
    augment_rotate: bool = True
    augment_flip: bool = True
    #: > 1: each training scene also scaled by a factor drawn log-uniformly from [1/s, s] (walking
    #: speeds and the map with them; scenes differ in speed, eth's walkers are the fastest); 1: off.
    augment_scale: float = 1.0
    augment_gap_prob: float = 0.0  # extra random history gaps (> 0: the scene graphs are rebuilt, not cached)
    #: Our option: Gaussian noise of this standard deviation (metres) on every observed history position of a
    #: training scene (a tracker's jitter; futures untouched), drawn afresh each time (graphs rebuilt, not cached).
    augment_jitter: float = 0.0
    #: Obstacle nodes from the model's own first pass (detached), as at inference; False = first pass only.
    two_pass: bool = True
    #: Simulated recordings (``--dataset ...+sim``) contribute every k-th window, so that ETH/UCY is not
    #: outweighed (24 simulated scenes give 6628 windows, an ETH/UCY split 3200-3900).
    sim_window_stride: int = 3
    #: Our option: simulated recordings also contribute their windows under ``p-c``, the histories as
    #: the robot's sensor sees them (occlusion gaps; futures complete), as the node gets them.
    sim_sensor_view: bool = False
    mode: str = "p"  # training condition: "p" (pad) or "f" (filtration)
    grad_clip: float = 5.0
    val_every: int = 1
    #: > 0: validate, keep and ship an exponential moving average of the weights (Polyak
    #: averaging, updated after every optimiser step with this decay); 0: the raw weights.
    ema_decay: float = 0.0


#: Keys of configs and checkpoints written before the settings got the node's names: ``{section: {old: new}}``.
RENAMED_KEYS: dict[str, dict[str, str]] = {"obstacles": {"od": "obstacle_distance", "max_nodes": "max_obstacle_nodes"}}
#: Keys such configs carry that are no model setting: ``occupied_threshold`` is the node's alone (``ServiceConfig``;
#: the grids of the datasets come with their own occupancy).
DROPPED_KEYS: dict[str, frozenset[str]] = {"obstacles": frozenset({"occupied_threshold"})}


def current_keys(section: str, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` of config ``section`` with old keys renamed (:data:`RENAMED_KEYS`) and dropped ones left out
    (:data:`DROPPED_KEYS`); a key given under both its old and its new name is an error."""
    renamed = RENAMED_KEYS.get(section, {})
    out = {k: v for k, v in values.items() if k not in renamed and k not in DROPPED_KEYS.get(section, frozenset())}
    for old, new in renamed.items():
        if old in values:
            if new in values and values[new] != values[old]:
                raise ValueError(f"{section}: {old} = {values[old]!r} and {new} = {values[new]!r} name one setting")
            out.setdefault(new, values[old])
    return out


#: Settings of the first network (checkpoints written before STGN-IT v2 carry none of these keys).
LEGACY_MODEL: dict[str, Any] = {"compensation": "fill", "adjacency": "scalar", "edge_message": False, "mode_head": False}


@dataclass
class StgnitConfig:
    """Everything a trained model needs to run: stored next to its weights."""

    model: ModelConfig = field(default_factory=ModelConfig)
    ordering: OrderingConfig = field(default_factory=OrderingConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], checkpoint: bool = False) -> StgnitConfig:
        """From :meth:`to_dict` output (or a config file). With ``checkpoint``, the config of a
        checkpoint of the first network (no ``compensation`` key) gets that network's settings
        (:data:`LEGACY_MODEL`), so it still loads and runs."""
        model = current_keys("model", dict(data.get("model", {})))
        if checkpoint and "compensation" not in model:
            model = {**LEGACY_MODEL, **model}
        return cls(
            model=build_dataclass(ModelConfig, model),
            ordering=build_dataclass(OrderingConfig, current_keys("ordering", dict(data.get("ordering", {})))),
            obstacles=build_dataclass(ObstacleConfig, current_keys("obstacles", dict(data.get("obstacles", {})))),
        )


def build_dataclass(cls: type, values: dict[str, Any]) -> Any:
    """Build dataclass ``cls`` from ``values``, rejecting unknown keys."""
    names = {f.name for f in fields(cls)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {sorted(unknown)}")
    return cls(**values)
