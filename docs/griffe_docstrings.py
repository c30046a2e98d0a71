"""A griffe extension for the API pages (mkdocs.yml, mkdocstrings' ``extensions``): the package's
docstrings use Sphinx roles (``:class:`~lidar_nav_envs.worlds.World```) and, in the env
classes, ``## Section`` headings (Gymnasium's layout). On the site a role becomes inline code
naming the object, and a docstring heading sits below the object's own heading."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|mod|meth|data|attr|exc|obj|const):`(~?)([^`]+)`")
HEADING = re.compile(r"^(#{1,3}) ", re.M)


def clean(text: str) -> str:
    """``text`` with Sphinx roles as inline code and headings moved below level 4."""

    def role(match: re.Match) -> str:
        target = match[2].strip()
        return f"`{target.rsplit('.', 1)[-1] if match[1] else target}`"

    return HEADING.sub(lambda m: "#" * (len(m[1]) + 3) + " ", ROLE.sub(role, text))


class SphinxRolesToCode(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = clean(obj.docstring.value)
