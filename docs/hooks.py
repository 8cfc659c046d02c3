"""MkDocs hooks: pages take text from its one home instead of a copy.

- ``<!-- help: ARGS -->`` becomes what ``collab ARGS --help`` prints, in a code block.
- ``<!-- study: FOLDER | SECTION -->`` becomes a study's summary from its committed
  ``FOLDER/README.md``: its title as a level-2 heading, then its section headed SECTION (to the
  next heading of the same or a higher level), the headings below that title lowered to fit.
- ``<!-- figure: PATH | CAPTION -->`` becomes that committed image of the repository, copied into
  the site, with its caption and its path.

A directive that names no such section, command or file fails the build.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parents[1]
DIRECTIVE = re.compile(r"<!-- (help|study|figure): (.*?) -->")
# where figures of the repository go in the site
FIGURES = "repository"
HEADING = re.compile(r"^(#+) (.*)$")


def section(title: str, markdown: str, *, top: int, source: str) -> str:
    """The section of ``markdown`` headed ``title``, its headings moved so that ``title``'s is at
    level ``top``; ``source`` names the file in the error when there is no such section."""
    lines = markdown.splitlines()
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
        raise PluginError(f"{source} has no section headed {title!r}")
    out, in_code = [], False
    for line in lines[start:end]:
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else HEADING.match(line)
        if match is not None:
            line = "#" * (len(match.group(1)) - level + top) + " " + match.group(2)
        out.append(line)
    return "\n".join(out)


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


def _arguments(value: str, count: int) -> list[str]:
    parts = [part.strip() for part in value.split("|")]
    if len(parts) != count or not all(parts):
        raise PluginError(f"a directive needs {count} arguments split by '|', got {value!r}")
    return parts


def _repository_file(path: str) -> Path:
    file = ROOT / path
    if Path(path).is_absolute() or ".." in Path(path).parts or not file.is_file():
        raise PluginError(f"{path!r} is not a file of the repository")
    return file


def study_summary(folder: str, heading: str) -> str:
    """A study's title (its README's first heading) at level 2, then its section headed
    ``heading`` below it, from the committed ``folder/README.md``."""
    readme = _repository_file(f"{folder}/README.md").read_text(encoding="utf-8")
    title = next((m.group(2) for m in map(HEADING.match, readme.splitlines()) if m), None)
    if title is None:
        raise PluginError(f"{folder}/README.md has no heading")
    body = section(heading, readme, top=3, source=f"{folder}/README.md")
    return f"## {title}\n\nFrom `{folder}/README.md`.\n\n{body}"


def figure(path: str, caption: str) -> str:
    """The image at ``path`` of the repository, as the site holds it (see ``on_files``)."""
    _repository_file(path)
    return f"![{caption}]({FIGURES}/{path})\n\n*{caption}* (`{path}`)"


def on_files(files: Any, config: Any) -> Any:
    """Copy into the site every repository image that a page's figure directive names."""
    from mkdocs.structure.files import File

    for page in [file for file in files if file.is_documentation_page()]:
        text = Path(page.abs_src_path).read_text(encoding="utf-8")
        for match in DIRECTIVE.finditer(text):
            if match.group(1) == "figure":
                path = _arguments(match.group(2), 2)[0]
                uri = f"{FIGURES}/{path}"
                if files.get_file_from_path(uri) is None:
                    files.append(
                        File.generated(config, uri, abs_src_path=str(_repository_file(path)))
                    )
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    def expand(match: re.Match[str]) -> str:
        kind, value = match.group(1), match.group(2).strip()
        if kind == "help":
            return command_help(value)
        if kind == "study":
            return study_summary(*_arguments(value, 2))
        return figure(*_arguments(value, 2))

    return DIRECTIVE.sub(expand, markdown)
