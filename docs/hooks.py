"""MkDocs hooks: pages take text from its one home instead of a copy.

- ``<!-- readme: TITLE -->`` becomes the README's section headed TITLE (to the next heading of
  the same or a higher level), its headings raised so that TITLE is the page's title, and its
  links to ``docs/`` pointed at the pages here.
- ``<!-- help: ARGS -->`` becomes what ``collab ARGS --help`` prints, in a code block.

A directive that names no such section or command fails the build.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parents[1]
DIRECTIVE = re.compile(r"<!-- (readme|help): (.*?) -->")
HEADING = re.compile(r"^(#+) (.*)$")


def readme_section(title: str, readme: str) -> str:
    """The section of ``readme`` headed ``title``, with its headings raised to start at ``#``."""
    lines = readme.splitlines()
    in_code = False
    start = level = None
    end = len(lines)
    for i, line in enumerate(lines):
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else HEADING.match(line)
        if match is None:
            continue
        depth = len(match.group(1))
        if start is None and match.group(2).strip() == title:
            start, level = i, depth
        elif start is not None and level is not None and depth <= level:
            end = i
            break
    if start is None or level is None:
        raise PluginError(f"README.md has no section headed {title!r}")
    out, in_code = [], False
    for line in lines[start:end]:
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else HEADING.match(line)
        if match is not None:
            line = "#" * (len(match.group(1)) - level + 1) + " " + match.group(2)
        out.append(line)
    return "\n".join(out).replace("](docs/", "](")


def command_help(args: str) -> str:
    """What ``collab ARGS --help`` prints."""
    from collabmarl.cli import main

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.suppress(SystemExit):
        code = main([*args.split(), "--help"])
        if code not in (0, None):
            raise PluginError(f"`collab {args} --help` exited with {code}")
    text = buffer.getvalue().rstrip()
    if not text:
        raise PluginError(f"`collab {args} --help` printed nothing")
    return f"```text\n{text}\n```"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    def expand(match: re.Match[str]) -> str:
        kind, value = match.group(1), match.group(2).strip()
        if kind == "help":
            return command_help(value)
        return readme_section(value, (ROOT / "README.md").read_text(encoding="utf-8"))

    return DIRECTIVE.sub(expand, markdown)
