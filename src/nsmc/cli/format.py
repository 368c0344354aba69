"""Help text without reST markup: docstrings serve as command descriptions.

Docstrings carry Sphinx markup (````x````, ``:func:`x```, ``::``), which ``--help``
should show as plain text. :class:`HelpFormatter` wraps a description paragraph by
paragraph but keeps indented blocks line for line (so a TOML example stays a block),
and strips the markup from the description and every option's help.
"""

from __future__ import annotations

import argparse
import inspect
import re
import textwrap

__all__ = ["HelpFormatter", "plain_text"]

_ROLE = re.compile(r":(?:[a-z]+:)?[a-z]+:`(~?)([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``([^`]+)``")
_INTERPRETED = re.compile(r"(?<![\w`])`([^`]+)`(?![\w`])")


def _role(match: re.Match[str]) -> str:
    text = match.group(2).strip()
    return text.rsplit(".", 1)[-1] if match.group(1) else text  # ~a.b.C shows C


def plain_text(text: str) -> str:
    """``text`` without reST roles, literals and literal-block markers."""
    text = _ROLE.sub(_role, text)
    text = _LITERAL.sub(r"\1", text)
    text = _INTERPRETED.sub(r"\1", text)
    return re.sub(r"(\S)::$", r"\1:", text, flags=re.MULTILINE)


class HelpFormatter(argparse.HelpFormatter):
    """Descriptions wrapped per paragraph, indented blocks kept as they are; no reST
    markup in descriptions or option help."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        blocks = []
        for para in re.split(r"\n\s*\n", plain_text(inspect.cleandoc(text))):
            lines = para.splitlines()
            if lines and all(x[:1].isspace() for x in lines[1:]) and lines[0][:1].isspace():
                blocks.append("\n".join(indent + x for x in lines))  # a literal block
            else:
                blocks.append(textwrap.fill(" ".join(para.split()), width,
                                            initial_indent=indent, subsequent_indent=indent))
        return "\n\n".join(blocks)

    def _expand_help(self, action: argparse.Action) -> str:
        return plain_text(super()._expand_help(action))
