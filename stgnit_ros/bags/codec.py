"""Messages between rclpy and rosbags: the Jazzy type store, conversion both ways, CDR bytes.

rclpy messages are what the node's code takes; rosbags dataclasses are what
the bag containers read and write (and what a type whose package is not
installed here, such as ``tf2_msgs``, comes as).
"""

from __future__ import annotations

import array
import dataclasses
import importlib
from functools import lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags type store of ROS 2 Jazzy."""
    return get_typestore(Stores.ROS2_JAZZY)


def message_class(msgtype: str) -> type:
    """``"pkg/msg/Name"`` -> the rclpy message class (ImportError if that package is missing)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _message_type_name(msg: Any) -> str:
    module = type(msg).__module__.split(".")  # e.g. visualization_msgs.msg._marker_array
    return f"{module[0]}/{module[1]}/{type(msg).__name__}"


def to_rosbags(msg: Any, store: Any = None) -> Any:
    """An rclpy message as the equal rosbags dataclass (Jazzy, or ``store``'s type of the same name), recursively.

    A rosbags dataclass is converted between stores the same way. Fields the target type lacks are dropped;
    fields it has and the message lacks (a ROS 1 header's ``seq``) are 0.
    """
    store = store or typestore()
    if hasattr(msg, "__msgtype__"):
        name = msg.__msgtype__
        source = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}
    else:
        name = _message_type_name(msg)
        source = {n: getattr(msg, n) for n in msg.get_fields_and_field_types()}
    cls = store.types[name]
    values = {}
    for f in dataclasses.fields(cls):
        if f.name == "__msgtype__":
            continue
        if f.name not in source:
            values[f.name] = 0
            continue
        value = source[f.name]
        if hasattr(value, "get_fields_and_field_types") or hasattr(value, "__msgtype__"):
            value = to_rosbags(value, store)
        elif isinstance(value, list) and value and (hasattr(value[0], "get_fields_and_field_types") or hasattr(value[0], "__msgtype__")):
            value = [to_rosbags(v, store) for v in value]
        elif isinstance(value, (array.array, np.ndarray)):
            value = np.asarray(value)
        elif isinstance(value, bytes):  # byte/octet fields
            value = value[0]
        values[f.name] = value
    return cls(**values)



def msgtype_of(msg: Any) -> str:
    """``"pkg/msg/Name"`` of an rclpy message or a rosbags dataclass."""
    return msg.__msgtype__ if hasattr(msg, "__msgtype__") else _message_type_name(msg)


def serialize(msg: Any) -> bytes:
    """CDR bytes of an rclpy message (or a rosbags Jazzy dataclass), padding zeroed (deterministic)."""
    return bytes(typestore().serialize_cdr(to_rosbags(msg), msgtype_of(msg)))


#: ``tf2_msgs/msg/TFMessage`` as ROS 1 defines it (rosbags' ROS 1 store does not carry it).
_ROS1_TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms\n"


def ros1_typestore() -> Any:
    """The rosbags type store of ROS 1 Noetic, with ``tf2_msgs/msg/TFMessage``."""
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(_ROS1_TF_MESSAGE, "tf2_msgs/msg/TFMessage"))
    return store


def from_rosbags(obj: Any, cls: type) -> Any:
    """A rosbags message dataclass (any store, e.g. ROS 1) as the rclpy message ``cls``: fields by name, the
    rest left at their defaults (a ROS 1 header's ``seq`` is dropped)."""
    msg = cls()
    for name, ftype in cls.get_fields_and_field_types().items():
        if not hasattr(obj, name):
            continue
        value = getattr(obj, name)
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):
            value = from_rosbags(value, type(current))
        elif ftype.startswith("sequence<") and "/" in ftype:
            package, name_ = ftype[len("sequence<"):-1].split(",")[0].split("/")
            inner = message_class(f"{package}/msg/{name_}")
            value = [from_rosbags(v, inner) for v in value]
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        elif ftype in ("byte", "octet") and isinstance(value, int):
            value = bytes([value])
        setattr(msg, name, value)
    return msg
