"""MkDocs hooks of the documentation site (mkdocs.yml ``hooks``), and the griffe
extension its API pages use (mkdocs.yml ``extensions``).

Matrices written in the pages as ``[[400 0] [0 135]]`` read to Markdown as reference
links (``[text][label]``), which the cross-reference plugin reports as missing targets;
outside code they are shown as code, as written.

The docstrings name other objects with Sphinx roles (``:class:`~nsmc.plants.Plant```),
which Markdown shows raw; :class:`SphinxRoles` shows each as code, the short name for a
``~`` target.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_MATRIX = re.compile(r"(?<!`)\[\[[-+0-9.eE ]+\](?: ?\[[-+0-9.eE ]+\])+\](?!`)")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def _code(text: str) -> str:
    return _MATRIX.sub(lambda m: f"`{m.group(0)}`", text)


def on_page_markdown(markdown: str, **kwargs: object) -> str:
    out, pos = [], 0
    for m in _FENCE.finditer(markdown):  # leave fenced code alone
        out += [_code(markdown[pos:m.start()]), m.group(0)]
        pos = m.end()
    return "".join(out + [_code(markdown[pos:])])


_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")


def _role(m: re.Match[str]) -> str:
    target = m.group(2)
    return f"`{target.rsplit('.', 1)[-1] if m.group(1) else target.lstrip('.')}`"


class SphinxRoles(griffe.Extension):
    """``:class:`~a.b.C``` -> ```C```, ``:func:`a.b``` -> ```a.b``` in every docstring."""

    def on_object(self, *, obj: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_role, obj.docstring.value)
