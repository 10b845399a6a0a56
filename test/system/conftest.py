"""The in-process isolation of ``test/ros`` for the system tests too: a namespace per test for every
``PredictorNode`` and a loud failure when a stale node is in the graph at the start (``test/ros/conftest.py``)."""

from test.ros.conftest import isolated_predictor_namespace

__all__ = ["isolated_predictor_namespace"]
