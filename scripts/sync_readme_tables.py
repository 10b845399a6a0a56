"""Copy the result tables of ``docs/results/eth_ucy.md`` (written by ``stgnit-eval``) into README.md.

Usage: .venv/bin/python scripts/sync_readme_tables.py [--check]

Each README section below holds copies of tables of an eth_ucy.md section (the n-th table of one
to the n-th of the other, optionally only the rows of one condition); everything else in the
README is left as it is. ``--check`` exits 1 when the README is out of date, changing nothing.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: (README heading, eth_ucy.md heading, [(README table index, eth_ucy.md table index, condition or None)])
SECTIONS = [
    ("### ETH/UCY, leave-one-scene-out (Table 1)", "## Table 1", [(0, 0, None), (1, 1, None)]),
    ("### Top-ranked mode (K = 1)", "## Top-ranked mode (ADE_1/FDE_1)", [(0, 0, None)]),
    ("### Top-ranked mode (K = 1)", "## Reliability of the top mode (scenes pooled)", [(1, 0, "p")]),
    ("### Goals (issue 9)", "## Goals", [(0, 0, None)]),
    ("### Ablations (minADE_3/minFDE_3)", "## Ablations (minADE_3/minFDE_3)", [(0, 0, None)]),
    ("### Predicted points inside occupied cells (all K modes, scored pedestrians)",
     "## Predicted points inside occupied cells (all K modes, scored pedestrians)", [(0, 0, None)]),
]


def section(lines: list[str], heading: str) -> tuple[int, int]:
    """``[start, end)`` line range of the section under ``heading`` (to the next heading of its level or above)."""
    start = lines.index(heading)
    level = len(heading) - len(heading.lstrip("#"))
    for k in range(start + 1, len(lines)):
        m = re.match(r"^(#+) ", lines[k])
        if m and len(m.group(1)) <= level:
            return start, k
    return start, len(lines)


def tables(lines: list[str], lo: int, hi: int) -> list[tuple[int, int]]:
    """``[start, end)`` line ranges of the Markdown tables in ``lines[lo:hi]``."""
    found, k = [], lo
    while k < hi:
        if lines[k].startswith("|"):
            j = k
            while j < hi and lines[j].startswith("|"):
                j += 1
            found.append((k, j))
            k = j
        else:
            k += 1
    return found


def sync(readme: list[str], source: list[str]) -> list[str]:
    out = list(readme)
    for r_head, s_head, pairs in SECTIONS:
        for r_idx, s_idx, cond in pairs:
            s_lo, s_hi = tables(source, *section(source, s_head))[s_idx]
            rows = source[s_lo:s_hi]
            if cond is not None:
                rows = rows[:2] + [r for r in rows[2:] if r.split("|")[1].strip() == cond]
            r_lo, r_hi = tables(out, *section(out, r_head))[r_idx]
            out[r_lo:r_hi] = rows
    return out


def main() -> None:
    readme_path = REPO / "README.md"
    readme = readme_path.read_text().splitlines()
    new = sync(readme, (REPO / "docs/results/eth_ucy.md").read_text().splitlines())
    if "--check" in sys.argv[1:]:
        sys.exit(0 if new == readme else 1)
    readme_path.write_text("\n".join(new) + "\n")


if __name__ == "__main__":
    main()
