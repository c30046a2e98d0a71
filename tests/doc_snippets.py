"""The ``python`` blocks of a Markdown file, as tests/test_docs.py and the installed wheel's test
run them: top-level fenced blocks only (not those shown inside a longer fence), a block marked
``<!-- norun -->`` on the line before its fence left out, one marked ``<!-- slow -->`` only
returned for ``kind="slow"``."""

from __future__ import annotations

import re

FENCE = re.compile(r"^(?P<fence>`{3,}|~{3,})(?P<info>[^`\n]*)$")
MARKER = re.compile(r"^<!--\s*(norun|slow)\s*-->\s*$")


def python_blocks(text: str, kind: str = "fast") -> list[str]:
    """The python blocks of ``kind`` (``"fast"``: unmarked; ``"slow"``: marked slow)."""
    blocks, lines = [], text.splitlines(keepends=True)
    i, previous = 0, ""
    while i < len(lines):
        opened = FENCE.match(lines[i].rstrip("\n"))
        if not opened:
            if lines[i].strip():
                previous = lines[i].strip()
            i += 1
            continue
        fence, info = opened["fence"], opened["info"].strip()
        body, i = [], i + 1
        while i < len(lines) and not re.match(
            rf"^{re.escape(fence[0])}{{{len(fence)},}}\s*$", lines[i]
        ):
            body.append(lines[i])
            i += 1
        i += 1
        marker = MARKER.match(previous)
        block_kind = marker[1] if marker else "fast"
        if info.split(" ")[0] == "python" and block_kind == kind:
            blocks.append("".join(body))
        previous = ""
    return blocks
