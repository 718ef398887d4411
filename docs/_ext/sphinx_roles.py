"""A griffe extension for the API reference: Sphinx cross-reference roles as code spans.

The package's docstrings name other objects the Sphinx way (``:class:`~asyncnav.pilots.Pilot```,
``:func:`evaluate```); Markdown would print the role's name beside the target. This turns each
role into an inline code span of the name the role displays (the last dotted part under ``~``).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|data|attr|mod|exc|obj|const):`(~?)([^`]+)`")


def _plain(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def _rewrite(obj: Any, seen: set[int]) -> None:
    if id(obj) in seen or getattr(obj, "is_alias", False):
        return
    seen.add(id(obj))
    if obj.docstring is not None:
        obj.docstring.value = _ROLE.sub(_plain, obj.docstring.value)
    for member in obj.members.values():
        _rewrite(member, seen)


class SphinxRoles(griffe.Extension):
    """Rewrites every docstring of a loaded package once it is complete."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        _rewrite(pkg, set())
