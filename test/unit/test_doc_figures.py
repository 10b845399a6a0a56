"""The figures in the user docs agree with their results files.

Every measured figure of README.md and of the docs this checks sits in a generated block
(``<!-- generated: NAME -->`` ... ``<!-- /generated -->``) that ``scripts/sync_readme_tables.py``
writes from a results file. These tests fail when a block was edited by hand or its results file
changed without the docs being regenerated, and when a measured figure is written outside a block.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def load_sync():
    spec = importlib.util.spec_from_file_location("sync_readme_tables", REPO / "scripts/sync_readme_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


sync = load_sync()

#: Docs whose every measured figure must come from a generated block, with the definitional
#: constants (not measurements) they may state outside one.
FIGURE_FREE = {
    "README.md": {"4.8 s", "0.4 s", "3.11", "3.12", "24.04", "2.0"},
    "docs/conditions.md": {"0.4 s", "4.8 s", "10 %", "2.5"},
    "docs/design-choices.md": {"0.4 s", "0.4 m", "0.1 m", "4 m", "2 m", "0.998", "0.001"},
}
#: What a measured figure looks like: a decimal, a percentage, a time or size with its unit, a ratio.
FIGURE = re.compile(r"\d+(?:\.\d+)?\s?(?:%|ms\b|MB\b|GB\b|minutes\b|s\b|m\b|x\b)|\b\d+\.\d+\b")


def prose(text: str) -> str:
    """``text`` without code fences, inline code, link targets, HTML comments and generated blocks."""
    out, inside, fence = [], False, False
    for line in text.splitlines():
        if sync.BEGIN.match(line):
            inside = True
        elif line == sync.END:
            inside = False
        elif line.startswith("```"):
            fence = not fence
        elif not inside and not fence:
            out.append(line)
    body = "\n".join(out)
    body = re.sub(r"`[^`]*`", "", body)
    body = re.sub(r"\]\([^)]*\)", "]", body)
    return re.sub(r"<!--.*?-->", "", body, flags=re.S)


def test_generated_blocks_match_their_results_files() -> None:
    """Catches a figure edited by hand in a block, or a results file updated without regenerating the docs."""
    assert sync.stale(REPO) == {}, "run: .venv/bin/python scripts/sync_readme_tables.py"


def test_every_readme_block_has_content() -> None:
    """Catches a block whose generator returns nothing (an empty table would pass the comparison)."""
    lines = (REPO / "README.md").read_text().splitlines()
    blocks = [(m.group(1), m.group(2).split()) for m in map(sync.BEGIN.match, lines) if m]
    assert {"accuracy", "speed", "demo-caption", "training", "clone-size"} <= {name for name, _ in blocks}
    for name, args in blocks:
        assert any(re.search(r"\d", line) for line in sync.BLOCKS[name](REPO, *args)), name


def test_an_edited_figure_fails_the_check() -> None:
    """Catches a comparison that does not look at the figures (the check must see a changed digit)."""
    lines, _ = sync.render((REPO / "README.md").read_text().splitlines(), REPO)  # current, whatever the file holds
    start = lines.index("<!-- generated: accuracy -->")
    row = next(k for k in range(start, len(lines)) if lines[k].startswith("| ETH/UCY"))
    edited = list(lines)
    fig = re.search(r"\d\.\d\d/", lines[row])
    old = fig.group(0)
    edited[row] = lines[row].replace(old, old[:3] + str((int(old[3]) + 1) % 10) + old[4:], 1)
    assert edited[row] != lines[row]
    _, changed = sync.render(edited, REPO)
    assert changed == ["accuracy"]
    restored, _ = sync.render(edited, REPO)
    assert restored[row] == lines[row]


def test_a_changed_results_file_fails_the_check(tmp_path: Path) -> None:
    """Catches a block that is not really read from its results file."""
    shutil.copytree(REPO / "docs/results", tmp_path / "docs/results")
    rel = "docs/results/eth_ucy.json"
    data = json.loads((REPO / rel).read_text())
    data["models"]["stgnit"]["p"]["avg"]["ade"] += 0.05
    (tmp_path / rel).write_text(json.dumps(data))
    blocks = dict(sync.BLOCKS, training=lambda _repo: sync.BLOCKS["training"](REPO))  # the weights stay in REPO
    current, _ = sync.render((REPO / "README.md").read_text().splitlines(), REPO)
    _, changed = sync.render(current, tmp_path, blocks)
    assert set(changed) == {"accuracy", "accuracy-ratios"}


def test_a_table_block_copies_its_file(tmp_path: Path) -> None:
    """Catches a ``table`` block that does not follow the file it names, or picks the wrong table."""
    (tmp_path / "r.md").write_text("# x\n\n| a |\n|---|\n| 1.5 |\n\ntext\n\n| b |\n|---|\n| 2.5 |\n")
    doc = ["<!-- generated: table r.md 2 -->", "| b |", "|---|", "| 2.6 |", sync.END]
    new, changed = sync.render(doc, tmp_path)
    assert changed == ["table r.md 2"] and new[-2] == "| 2.5 |"
    assert sync.render(new, tmp_path)[1] == []


def test_an_unknown_or_unclosed_block_is_refused() -> None:
    """Catches a typo in a block name, which would otherwise leave a hand-written figure unchecked."""
    with pytest.raises(ValueError, match="unknown"):
        sync.render(["<!-- generated: no-such-block -->", "1.23", sync.END], REPO)
    with pytest.raises(ValueError, match="not closed"):
        sync.render(["<!-- generated: accuracy -->", "1.23"], REPO)


@pytest.mark.parametrize("rel", sorted(FIGURE_FREE))
def test_no_measured_figure_outside_a_generated_block(rel: str) -> None:
    """Catches a figure typed into the prose, where no results file stands behind it."""
    found = [m.group(0).strip() for m in FIGURE.finditer(prose((REPO / rel).read_text()))]
    assert [f for f in found if f not in FIGURE_FREE[rel]] == []


def test_the_figure_pattern_sees_figures() -> None:
    """Catches a pattern or a prose filter that lets figures through."""
    text = "p99 103.5 ms, 0.94 %, 0.831 x CVM-3, 82 minutes.\n`0.5` and [a](b/1.5.md)\n<!-- generated: speed -->\n7.5\n<!-- /generated -->"
    assert [m.group(0).strip() for m in FIGURE.finditer(prose(text))] == ["103.5 ms", "0.94 %", "0.831 x", "82 minutes"]
