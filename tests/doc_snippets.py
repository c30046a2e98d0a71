"""The ``python`` blocks of a Markdown file, as tests/test_docs.py and the installed wheel's test
run them: top-level fenced blocks only (not those shown inside a longer fence), a block marked
``<!-- norun -->`` on the line before its fence left out, one marked ``<!-- slow -->`` only
returned for ``kind="slow"``."""

from __future__ import annotations

import re

FENCE = re.compile(r"^(?P<fence>`{3,}|~{3,})(?P<info>[^`\n]*)$")
MARKER = re.compile(r"^<!--\s*(norun|slow)\s*-->\s*$")


def fenced_blocks(text: str) -> list[tuple[str, str, str]]:
    """``(language, marker, body)`` of each top-level fenced block of a Markdown file, in order:
    ``marker`` is ``"norun"`` or ``"slow"`` where that comment stands on the line before the
    fence, else ``"fast"``."""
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
        blocks.append((info.split(" ")[0], marker[1] if marker else "fast", "".join(body)))
        previous = ""
    return blocks


def python_blocks(text: str, kind: str = "fast") -> list[str]:
    """The python blocks of ``kind`` (``"fast"``: unmarked; ``"slow"``: marked slow)."""
    return [
        body
        for language, marker, body in fenced_blocks(text)
        if (language, marker) == ("python", kind)
    ]


SHELL = frozenset({"bash", "sh", "shell", "console"})
ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")


def shell_commands(text: str) -> list[list[str]]:
    """The commands of the top-level ``bash`` blocks of a Markdown file, in order, each as its
    argv (continued lines joined, comments dropped, a leading ``VAR=value`` left out, a line of
    several commands split at ``&&`` and ``;``); blocks marked ``<!-- norun -->`` left out."""
    import shlex

    commands = []
    for language, marker, body in fenced_blocks(text):
        if language not in SHELL or marker == "norun":
            continue
        for line in body.replace("\\\n", " ").splitlines():
            command: list[str] = []
            for word in [*shlex.split(line, comments=True), ";"]:
                if word in ("&&", ";", "||"):
                    while command and ASSIGNMENT.match(command[0]):
                        command.pop(0)
                    if command:
                        commands.append(command)
                    command = []
                else:
                    command.append(word)
    return commands
