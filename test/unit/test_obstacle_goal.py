"""The obstacle nodes' goal with the stop layer on in both arms (``learn/results.goal_rows``)."""

from __future__ import annotations

from stgnit_ros.learn.results import goal_rows


def _res(full: dict[str, float], without: dict[str, float]) -> dict:
    def cells(values: dict[str, float]) -> dict:
        return {"p": {scene: {"ade": ade, "fde": 2 * ade, "n": 10} for scene, ade in values.items()}}

    return {"models": {"stgnit": cells(full), "stgnit_wo_obs_stop": cells(without)}, "inside_obstacles": {}}


def _row(res: dict) -> tuple[str, str, bool] | None:
    return next((r for r in goal_rows(res) if r[0].startswith("stop layer in both arms")), None)


def test_the_goal_compares_the_eth_hotel_means_through_the_stop_layer() -> None:
    """Catches the row comparing one scene only, the wrong direction, or missing when both arms are measured."""
    met = _row(_res({"eth": 0.70, "hotel": 0.30}, {"eth": 0.74, "hotel": 0.32}))  # mean 0.50 -> 0.53: +6 %
    assert met is not None and met[2] and "+6.0 %" in met[1]
    missed = _row(_res({"eth": 0.70, "hotel": 0.30}, {"eth": 0.80, "hotel": 0.21}))  # mean 0.505: +1 %, eth alone +14 %
    assert missed is not None and not missed[2]
    assert _row(_res({"eth": 0.70, "hotel": 0.30}, {"eth": 0.74})) is None  # hotel not measured: no row
