"""Generated Markdown reports with hand-written notes: the part of the file above ``<!-- notes -->`` is generated
(rewritten on every run), the part below it is kept as it was."""

from __future__ import annotations

from pathlib import Path

#: The line that separates a report's generated part from its notes.
NOTES_MARKER = "<!-- notes -->"


def write_keeping_notes(path: Path, lines: list[str]) -> None:
    """Write ``lines`` (the generated part) to ``path``, followed by the notes already below its marker (none if the
    file or the marker does not exist yet)."""
    text = path.read_text() if path.exists() else ""
    notes = text.split(NOTES_MARKER, 1)[1] if NOTES_MARKER in text else "\n"
    path.write_text("\n".join(lines) + "\n\n" + NOTES_MARKER + notes)
