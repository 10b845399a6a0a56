"""``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, one status): the service's health report, and the node's
own state (lifecycle, clock, start-up problems, inputs) merged into it."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from stgnit_ros.core.service import Health
from stgnit_ros.ros.messages import ns_to_stamp

#: Names of the levels, as the node reports its clock.
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR"}


def mode_order(ranked: bool, guess_first: bool) -> str:
    """What mode 0 and the order of the published modes mean (``/diagnostics`` "modes")."""
    if not ranked:
        return "unranked (probability 1/K each)"
    if guess_first:
        return "ranked, single guess first (mode 0: trained for the least expected error; the others by probability)"
    return "ranked (the model scores its modes; mode 0 the most probable)"


def diagnostics_message(health: Health, stamp_ns: int, name: str, warn: str = "") -> DiagnosticArray:
    """``diagnostic_msgs/DiagnosticArray`` with one status; WARN with message ``warn`` if given."""
    values = {
        "tracks held": health.tracks_held,
        "tracks predicted": health.tracks_predicted,
        "tracks waiting for the condition": health.tracks_waiting,
        "obstacle nodes used": health.obstacle_nodes,
        "callback latency p50 (ms)": f"{health.latency_p50_ms:.1f}",
        "callback latency p99 (ms)": f"{health.latency_p99_ms:.1f}",
        "deadline misses": health.deadline_misses,
        "ticks": health.ticks,
        "map": health.map_state,
        "tracks with a fallback path": health.tracks_fallback,
        "missed ticks": health.missed_ticks,
        "input lag (ms)": "n/a" if not np.isfinite(health.input_lag_ms) else f"{health.input_lag_ms:.1f}",
        "scene groups": health.scene_groups,
        "global frame": health.global_frame,
        "modes": mode_order(health.ranked, health.guess_first),
    }
    values.update({f"dropped: {k}": v for k, v in health.dropped.items()})
    values.update({f"skipped: {k}": v for k, v in health.skipped.items()})
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
        name=f"{name}: prediction",
        message=warn or f"predicting {health.tracks_predicted} of {health.tracks_held} tracks",
        hardware_id=name,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )
    return DiagnosticArray(header=Header(stamp=ns_to_stamp(stamp_ns)), status=[status])


def not_predicting_message(name: str, state: str, stamp_ns: int) -> DiagnosticArray:
    """The report of a node without a service (unconfigured, finalized): OK, ``<state>: not predicting``."""
    status = DiagnosticStatus(name=f"{name}: prediction", hardware_id=name, level=DiagnosticStatus.OK,
                              message=f"{state}: not predicting")
    return DiagnosticArray(header=Header(stamp=ns_to_stamp(stamp_ns)), status=[status])


def level_of(status: DiagnosticStatus) -> int:
    """``status.level`` as an int (rclpy holds it as one byte)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def merge_node_state(msg: DiagnosticArray, problems: list[tuple[int, str]], extra: dict[str, str], state: str) -> DiagnosticArray:
    """Add the node's ``extra`` values (keys the service reports already are kept) and its ``problems``
    (``(level, text)``) to ``msg``'s status: the level is the highest; the message names every problem above OK
    (every one while not ``active``) and the service's own message if that was above OK."""
    status = msg.status[0]
    have = {kv.key for kv in status.values}
    status.values.extend(KeyValue(key=k, value=str(v)) for k, v in extra.items() if k not in have)
    if problems:
        level = max([level_of(status)] + [lv for lv, _ in problems])
        texts = [text for lv, text in problems if lv > 0 or state != "active"]
        if level_of(status) > 0:
            texts.append(status.message)
        status.level = bytes([level])
        status.message = "; ".join(texts) if texts else status.message
    return msg


def node_problems(state: str, clock: tuple[int, str], configure_error: str | None, duplicate_name: str,
                  unknown_parameters: list[str], frames_problem: str) -> list[tuple[int, str]]:
    """The node's own ``(level, text)`` problems: a failed configure, the clock (``(level, text)``, while active),
    another node of the same name, unknown parameters, inactive (OK), ``frames_problem`` (no transform source:
    WARN while configured; "" = none)."""
    problems: list[tuple[int, str]] = []
    if configure_error:
        problems.append((2, f"configure failed: {configure_error}"))
    if state == "active" and clock[0]:
        problems.append(clock)
    if duplicate_name:
        problems.append((1, duplicate_name))
    if unknown_parameters:
        problems.append((1, f"unknown parameters ignored: {', '.join(unknown_parameters)}"))
    if state == "inactive":
        problems.append((0, "inactive (lifecycle): not predicting"))
    if frames_problem and state in ("inactive", "active"):
        problems.append((1, frames_problem))
    return problems


def frames_dropped(status: DiagnosticStatus) -> int:
    """Observations and maps ``status`` counts as dropped for their frame."""
    return sum(int(kv.value) for kv in status.values
               if kv.key.startswith("dropped: ") and "frame" in kv.key and kv.value.isdigit())
