"""A Griffe extension for the API reference: doctest blocks become code blocks.

Most docstrings here show examples as bare ``>>>`` blocks, which Markdown would run together
into a paragraph (and read ``[a][b]`` in their output as a link). Each block outside a numpy
``Examples`` section, from its first ``>>>`` line to the next blank line, is fenced as
``pycon``; the numpy parser already does this inside ``Examples``.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

UNDERLINE = re.compile(r"^\s*-{3,}\s*$")


def fence_doctests(text: str) -> str:
    """``text`` with each doctest block outside an ``Examples`` section fenced as ``pycon``."""
    lines = text.splitlines()
    out: list[str] = []
    in_examples = in_fence = in_block = False
    out_indent = ""
    for i, line in enumerate(lines):
        stripped = line.strip()
        if i + 1 < len(lines) and stripped and UNDERLINE.match(lines[i + 1]):
            in_examples = stripped == "Examples"
        if stripped.startswith("```"):
            in_fence = not in_fence
        if in_block and not stripped:
            out.append(out_indent + "```")
            in_block = False
        if not (in_block or in_fence or in_examples) and stripped.startswith(">>>"):
            out_indent = line[: len(line) - len(line.lstrip())]
            out.append(out_indent + "```pycon")
            in_block = True
        out.append(line)
    if in_block:
        out.append(out_indent + "```")
    return "\n".join(out)


class FenceDoctests(griffe.Extension):
    """Fences the doctest blocks of every docstring (see :func:`fence_doctests`)."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = fence_doctests(obj.docstring.value)
