"""The documentation site: `make docs` builds it strictly, its pages take the commands' --help
texts and the studies' verdicts, and a broken reference fails the build. The root README is a
landing page: short, its links resolve, and its Python runs as it stands."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parents[1]
MKDOCS = [sys.executable, "-m", "mkdocs", "build", "--strict"]
ENV = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _module("hooks")
griffe_doctests = _module("griffe_doctests")


def _build(cwd: Path, site: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*MKDOCS, "--site-dir", str(site)],
        cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_the_site_builds_with_the_manual_and_every_commands_help(tmp_path):
    done = _build(ROOT, tmp_path / "site")
    assert done.returncode == 0, done.stderr[-3000:]
    site = tmp_path / "site"
    training = (site / "training" / "index.html").read_text()
    assert 'id="the-coalition-group"' in training and 'href="../paper-notes/"' in training
    train = (site / "commands" / "train" / "index.html").read_text()
    assert "coalition.dynamic.&lt;key&gt;=" in train  # from cli.TRAIN_HELP
    runs = (site / "commands" / "benchmark" / "index.html").read_text()
    assert "rerun the same command to resume" in runs
    entropy = (site / "reference" / "entropy" / "index.html").read_text()
    assert "greedy_tree" in entropy
    assert '<span class="gp">&gt;&gt;&gt;' in entropy  # doctests highlighted as code
    results = (site / "results" / "index.html").read_text()
    verdicts = (ROOT / "results" / "dynamic" / "README.md").read_text().split("## Verdict")[1]
    assert "SE labels beat the hand-set static label on balance" in verdicts
    assert "SE labels beat the hand-set static label on balance" in results
    figures = re.findall(r'<img alt="[^"]*" src="\.\./(repository/[^"]+)"', results)
    assert len(figures) >= 4
    for figure in figures:  # each is the committed image, byte for byte
        committed = ROOT / figure.removeprefix("repository/")
        assert (site / figure).read_bytes() == committed.read_bytes()


@pytest.mark.heavy
def test_a_broken_link_fails_the_build(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", copy / "docs")
    shutil.copy(ROOT / "mkdocs.yml", copy / "mkdocs.yml")
    for name in ("src", "results"):
        (copy / name).symlink_to(ROOT / name)
    with (copy / "docs" / "index.md").open("a") as page:
        page.write("\nSee [the missing page](no-such-page.md).\n")
    done = _build(copy, tmp_path / "site")
    assert done.returncode != 0
    assert "no-such-page.md" in done.stderr


README = """# title
intro
## A
text [notes](paper-notes.md)
```bash
# a comment, not a heading
```
### A.1
more
## B
other
"""


def test_a_section_runs_to_the_next_heading_of_its_level_with_headings_raised():
    assert hooks.section("A", README, top=1, source="R.md").splitlines() == [
        "# A",
        "text [notes](paper-notes.md)",
        "```bash",
        "# a comment, not a heading",
        "```",
        "## A.1",
        "more",
    ]
    assert hooks.section("B", README, top=1, source="R.md") == "# B\nother"


def test_a_directive_naming_nothing_fails():
    with pytest.raises(PluginError, match="R.md has no section headed 'C'"):
        hooks.section("C", README, top=1, source="R.md")
    with pytest.raises(PluginError, match="collab nosuch --help"):
        hooks.command_help("nosuch")


def test_a_study_summary_is_its_title_then_its_section_lowered(tmp_path, monkeypatch):
    monkeypatch.setattr(hooks, "ROOT", tmp_path)
    (tmp_path / "study").mkdir()
    (tmp_path / "study" / "README.md").write_text(
        "# The study\nintro\n## Verdict\nit holds\n### Why\ndata\n## Commands\nrun it\n"
    )
    assert hooks.study_summary("study", "Verdict").splitlines() == [
        "## The study", "", "From `study/README.md`.", "",
        "### Verdict", "it holds", "#### Why", "data",
    ]  # fmt: skip
    with pytest.raises(PluginError, match="study/README.md has no section headed 'Plots'"):
        hooks.study_summary("study", "Plots")
    with pytest.raises(PluginError, match="'other/README.md' is not a file"):
        hooks.study_summary("other", "Verdict")


def test_a_figure_must_be_a_file_inside_the_repository(tmp_path, monkeypatch):
    monkeypatch.setattr(hooks, "ROOT", tmp_path / "repo")
    (tmp_path / "repo").mkdir()
    (tmp_path / "repo" / "a.png").write_bytes(b"png")
    (tmp_path / "outside.png").write_bytes(b"png")
    assert hooks.figure("a.png", "A plot") == "![A plot](repository/a.png)\n\n*A plot* (`a.png`)"
    for path in ("b.png", "../outside.png", "/etc/hostname"):
        with pytest.raises(PluginError, match="is not a file of the repository"):
            hooks.figure(path, "A plot")
    with pytest.raises(PluginError, match="needs 2 arguments"):
        hooks._arguments("a.png", 2)


def test_doctest_blocks_are_fenced_except_in_numpy_examples():
    text = "Intro.\n\n    >>> f([1])[0]\n    [2][0]\n\nAfter.\n\nExamples\n--------\n>>> g()\n1"
    assert griffe_doctests.fence_doctests(text) == (
        "Intro.\n\n    ```pycon\n    >>> f([1])[0]\n    [2][0]\n    ```\n\nAfter.\n\n"
        "Examples\n--------\n>>> g()\n1"
    )


LANDING = (ROOT / "README.md").read_text()
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def test_the_readme_is_a_landing_page_whose_links_resolve():
    assert len(LANDING.splitlines()) <= 150, "the manual's home is docs/; keep the README short"
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", LANDING)
    assert len(links) > 20
    missing = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert missing == []


def test_the_readme_python_runs_as_it_stands_and_prints_what_it_says(tmp_path):
    """Each ```python block of the README, run as a script from an empty folder."""
    blocks = PYTHON_BLOCK.findall(LANDING)
    assert len(blocks) == 2
    printed = []
    for i, block in enumerate(blocks):
        assert len(block.splitlines()) <= 12, "a README example is about ten lines"
        (tmp_path / f"block{i}.py").write_text(block)
        done = subprocess.run(
            [sys.executable, f"block{i}.py"], cwd=tmp_path, capture_output=True, text=True,
            timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1"},
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-3000:]
        printed.append(done.stdout.splitlines())
    (folder,) = printed[0][-1:]  # the label: the run folder it trained, with its config
    assert Path(folder).is_relative_to(tmp_path) and "c-mappo_balance" in Path(folder).name
    assert (Path(folder) / "collab_config.yaml").is_file()
    # structural entropy: what its comments say the prints print
    assert printed[1] == ["H1 2.000 >= H2 1.000 >= Hinf 1.000", "[0 0 1 1]"]
    for line in printed[1]:
        assert f"# {line}" in blocks[1] or f": {line}" in blocks[1]
