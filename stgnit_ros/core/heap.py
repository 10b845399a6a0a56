"""The garbage collector and the tick's latency: the heap made at start-up is left out of full collections."""

from __future__ import annotations

import gc


def freeze_startup_heap() -> None:
    """Take what exists now (torch, the model, rclpy) out of the garbage collector's full collections.

    A full (generation 2) collection walks every tracked object: with torch and
    rclpy loaded that is over 200 000 objects and about 120 ms on a 2-core
    machine, every few hundred ticks: a p99 of 120 ms for a 5 ms tick
    (``stgnit-bench``). After ``gc.freeze()`` it walks only what was made later.
    """
    gc.collect()
    gc.freeze()
