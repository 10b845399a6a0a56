"""The node's ROS parameters: one per :class:`ServiceConfig` field, plus ``autostart``.

Declared with descriptors (description, range, read-only). The names in
``ServiceConfig.RUNTIME_TUNABLE`` are dynamic (``ros2 param set``), the rest are
read-only (they need a restart: ``model_path``, ``device``, ``rate_hz``...).
An integer given for a float parameter (``rate_hz: 5`` in a params file,
``ros2 param set ... obstacle_distance 1``) is taken as that float. Names in
the parameter overrides that the node does not know (a typo such as
``obstacle_distnace``) are reported by :func:`unknown_overrides`.
"""

from __future__ import annotations

import difflib
from dataclasses import fields
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from stgnit_ros.core.service import ServiceConfig

#: ``autostart``: configure and activate at start (alone with ``ros2 run``); false = wait for a lifecycle manager.
AUTOSTART = "autostart"
#: ``bond_heartbeat_period`` (Nav2's name and default, s): with bondpy importable, a bond with the lifecycle manager
#: is formed at activate (as ``nav2_util::LifecycleNode`` does); 0 = no bond.
BOND_HEARTBEAT_PERIOD = "bond_heartbeat_period"
#: The node's own parameters beside the :class:`ServiceConfig` fields.
NODE_OWN = frozenset({AUTOSTART, BOND_HEARTBEAT_PERIOD})
#: Parameters rclpy declares itself, and override prefixes it handles (QoS overrides).
_ROS_OWN = frozenset({"use_sim_time", "start_type_description_service"})
_ROS_OWN_PREFIXES = ("qos_overrides.",)


def parameter_overrides(node: Node) -> dict[str, Parameter]:
    """``{name: Parameter}`` of the node's parameter overrides (params files, ``-p``, ``parameter_overrides=``).

    rclpy has no public accessor for them: they are read from ``Node._parameter_overrides``, here alone. Raises
    RuntimeError (configure fails with it) when rclpy no longer keeps them there, rather than silently reading none;
    ``test/ros/test_parameters.py`` checks this against the installed rclpy.
    """
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict) or not all(isinstance(p, Parameter) for p in overrides.values()):
        raise RuntimeError(f"this rclpy's Node._parameter_overrides is gone or changed (found {type(overrides).__name__}): "
                           "stgnit_ros.ros.parameters.parameter_overrides needs updating")
    return dict(overrides)


def service_fields() -> dict[str, Any]:
    """``{name: default}`` of every :class:`ServiceConfig` field."""
    defaults = ServiceConfig()
    return {f.name: getattr(defaults, f.name) for f in fields(ServiceConfig)}


def runtime_tunable() -> frozenset[str]:
    """Names that may change while the node runs (``ServiceConfig.RUNTIME_TUNABLE``)."""
    return ServiceConfig.RUNTIME_TUNABLE


def descriptor(name: str, description: str, default: Any, bounds: tuple[float, float] | None, read_only: bool) -> ParameterDescriptor:
    """A descriptor with the description, the range of ints and floats, and read-only for restart-only settings."""
    desc = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if bounds is None or isinstance(default, bool):
        return desc
    if isinstance(default, int):
        desc.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]), step=1)]
    elif isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    return desc


def as_declared_type(param: Parameter, default: Any) -> Parameter:
    """``param`` with an integer value turned into a float where the parameter is a float (``rate_hz: 5``)."""
    if isinstance(default, float) and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    return param


def declare_parameters(node: Node) -> dict[str, str]:
    """Declare ``autostart``, ``bond_heartbeat_period`` and one parameter per :class:`ServiceConfig` field on ``node``.

    Returns ``{name: reason}`` of overrides that could not be used (wrong type,
    out of range): those parameters keep their default and configuring fails
    with the reason, so a bad params file never goes unnoticed.
    """
    overrides = parameter_overrides(node)
    tunable = runtime_tunable()
    problems: dict[str, str] = {}
    defaults = service_fields()
    node.declare_parameter(AUTOSTART, True, ParameterDescriptor(
        name=AUTOSTART, read_only=True,
        description="configure and activate at start (true: runs alone with ros2 run); false: wait for a lifecycle manager"))
    bond = as_declared_type(overrides.get(BOND_HEARTBEAT_PERIOD, Parameter(BOND_HEARTBEAT_PERIOD, value=0.1)), 0.1)
    if bond.type_ != Parameter.Type.DOUBLE or not 0.0 <= bond.value <= 10.0:
        problems[BOND_HEARTBEAT_PERIOD] = f"{BOND_HEARTBEAT_PERIOD} = {bond.value!r}: expected seconds in [0, 10]"
        bond = Parameter(BOND_HEARTBEAT_PERIOD, value=0.1)
    node.declare_parameter(BOND_HEARTBEAT_PERIOD, bond.value, ParameterDescriptor(
        name=BOND_HEARTBEAT_PERIOD, read_only=True,
        floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0, step=0.0)],
        description="s between bond heartbeats to the Nav2 lifecycle manager (formed at activate where bondpy is "
                    "importable); 0 = no bond (then set the manager's bond_timeout to 0.0)"), ignore_override=True)
    for f in fields(ServiceConfig):
        default = defaults[f.name]
        desc = descriptor(f.name, f.metadata["description"], default, f.metadata.get("range"), f.name not in tunable)
        value = default
        if f.name in overrides:
            given = as_declared_type(overrides[f.name], default)
            expected = Parameter.Type.from_parameter_value(default)
            if given.type_ != expected:
                problems[f.name] = f"{f.name} = {given.value!r} is a {given.type_.name.lower()}, expected a {expected.name.lower()}"
                given = Parameter(f.name, value=default)
            value = given.value
        try:
            node.declare_parameter(f.name, value, desc, ignore_override=True)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several types for a bad override
            problems[f.name] = f"{f.name} = {value!r} cannot be used: {exc}"
            node.declare_parameter(f.name, default, desc, ignore_override=True)
    return problems


def read_config(node: Node, changes: dict[str, Any] | None = None) -> ServiceConfig:
    """The :class:`ServiceConfig` of the node's parameter values, with ``changes`` applied (``ValueError`` if invalid)."""
    values = {}
    for name, default in service_fields().items():
        value = node.get_parameter(name).value
        values[name] = list(value) if isinstance(default, list) else value
    return ServiceConfig(**{**values, **(changes or {})})


def unknown_overrides(node: Node) -> list[str]:
    """Override names (params file, ``-p``) the node does not know, each with a close match if there is one."""
    known = set(service_fields()) | NODE_OWN | _ROS_OWN
    out = []
    for name in sorted(parameter_overrides(node)):
        if name in known or node.has_parameter(name) or name.startswith(_ROS_OWN_PREFIXES):
            continue
        close = difflib.get_close_matches(name, sorted(service_fields()), n=1)
        out.append(f"{name} (did you mean {close[0]}?)" if close else name)
    return out


def integer_to_float(params: list[Parameter]) -> list[Parameter]:
    """Pre-set callback: an integer for a float parameter becomes that float (``ros2 param set ... rate 1``)."""
    defaults = service_fields()
    return [as_declared_type(p, defaults[p.name]) if p.name in defaults else p for p in params]


def changes_of(params: list[Parameter]) -> dict[str, Any]:
    """``{name: value}`` of the :class:`ServiceConfig` fields among ``params`` (lists as lists)."""
    defaults = service_fields()
    return {p.name: (list(p.value) if isinstance(defaults[p.name], list) else p.value) for p in params if p.name in defaults}
