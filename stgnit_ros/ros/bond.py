"""Nav2's bond with the lifecycle manager (``bondpy``, where the ROS install has ``bond_core``; the PyPI wheels do
not): formed at activate, broken at deactivate, and what state it is in, for ``/diagnostics``."""

from __future__ import annotations

from typing import Any

try:  # a ROS install with bond_core has it; the PyPI wheels do not
    from bondpy.bondpy import Bond
except ImportError:  # pragma: no cover - depends on the install
    Bond = None

#: Seconds without a heartbeat after which the bond counts as broken (nav2_util's value).
HEARTBEAT_TIMEOUT_S = 4.0


def bond_available() -> bool:
    return Bond is not None


class ManagerBond:
    """The node's bond with a Nav2 lifecycle manager (topic ``bond``, id = node name), as nav2_util forms it."""

    def __init__(self, node: Any) -> None:
        self._node = node
        #: The running ``bondpy`` bond, or None.
        self.bond: Any = None
        #: Its state in words ("" = never asked to form one).
        self.note = ""

    def start(self, period_s: float) -> None:
        """At activate: form the bond, heartbeat every ``period_s`` (0 = off); says why where it cannot."""
        if period_s <= 0.0 or self.bond is not None:
            self.note = "off (bond_heartbeat_period 0)" if period_s <= 0.0 else self.note
            return
        if not bond_available():
            self.note = ("not formed: bondpy is not importable (install ros-jazzy-bondpy); a Nav2 lifecycle manager "
                         "managing this node needs bond_timeout: 0.0")
            self._node.get_logger().warning(f"bond {self.note}")
            return
        self.bond = Bond("bond", self._node.get_name(), self._node, on_broken=self._broken, on_formed=self._formed)
        self.bond.heartbeat_period = period_s
        self.bond.heartbeat_timeout = HEARTBEAT_TIMEOUT_S
        self.bond.start()
        self.note = f"started (heartbeat every {period_s:g} s), waiting for the lifecycle manager"

    def _formed(self) -> None:
        self.note = "formed with the lifecycle manager"

    def _broken(self) -> None:
        self.note = ("broken or never formed: no lifecycle manager on this bond (one with bond_timeout 0.0 forms "
                     "none), or it stopped")

    def stop(self) -> None:
        """At deactivate (and whenever activity stops): break the bond, if one runs."""
        if self.bond is not None:
            self.bond.shutdown()
            self.bond = None
            self.note = "broken (not active)"
