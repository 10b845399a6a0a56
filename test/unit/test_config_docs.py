"""The parameter documentation agrees with ServiceConfig: config/predictor.yaml's [dynamic] marks and docs/node.md's table."""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

import yaml

from stgnit_ros.core.service import ServiceConfig

REPO = Path(__file__).resolve().parents[2]


def yaml_lines() -> dict[str, str]:
    """``{parameter: its line}`` of config/predictor.yaml."""
    out = {}
    for line in (REPO / "config" / "predictor.yaml").read_text().splitlines():
        m = re.match(r"^\s{4}(\w+):", line)
        if m:
            out[m.group(1)] = line
    return out


def test_predictor_yaml_marks_exactly_the_runtime_tunable_parameters() -> None:
    lines = yaml_lines()
    assert set(lines) == {f.name for f in fields(ServiceConfig)}
    marked = {name for name, line in lines.items() if "[dynamic]" in line}
    assert marked == set(ServiceConfig.RUNTIME_TUNABLE)
    data = yaml.safe_load((REPO / "config" / "predictor.yaml").read_text())
    assert ServiceConfig.from_dict(data["/**/stgnit_predictor"]["ros__parameters"]) == ServiceConfig()


def test_node_docs_parameter_table() -> None:
    """docs/node.md lists every parameter once, with its default and whether it is dynamic."""
    rows = {}
    for line in (REPO / "docs" / "node.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and re.fullmatch(r"`\w+`", cells[0]):
            rows[cells[0].strip("`")] = cells
    names = {f.name for f in fields(ServiceConfig)}
    assert names <= set(rows), f"not in docs/node.md's table: {sorted(names - set(rows))}"
    defaults = ServiceConfig()
    for name in names:
        _, default, _, dynamic, meaning = rows[name]
        assert dynamic == ("yes" if name in ServiceConfig.RUNTIME_TUNABLE else "no"), name
        value = getattr(defaults, name)
        shown = default.strip("`").replace('"', "")
        if isinstance(value, bool):
            assert shown == str(value).lower(), name
        elif isinstance(value, (int, float)):
            assert float(shown) == value, name
        elif isinstance(value, list):
            assert yaml.safe_load(default.strip("`")) == value, name
        else:
            assert shown == value, name
        assert meaning, name
