"""A griffe extension for the API reference: Sphinx roles in our docstrings as inline code.

The docstrings are numpy style and name other objects the Sphinx way (``:class:`Tube```,
``:func:`~pipeline.tubes.liu```), which Markdown would show verbatim. This renders each role as
the code span a reader of the source sees: the name, with a leading ``~`` keeping only its last
component, as Sphinx does. mkdocs.yml loads it from this path.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|obj|exc|const):`([^`]+)`")


def _code(match: re.Match[str]) -> str:
    target = match.group(1)
    if "<" in target and target.endswith(">"):  # :role:`text <target>`
        return f"`{target[: target.index('<')].strip()}`"
    if target.startswith("~"):
        return f"`{target[1:].rsplit('.', 1)[-1]}`"
    return f"`{target}`"


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx cross-reference roles in every docstring as Markdown code spans."""

    def on_instance(self, *, node: Any, obj: griffe.Object, agent: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_code, obj.docstring.value)
