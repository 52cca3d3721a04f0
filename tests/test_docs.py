"""The docs: the README and the Sphinx site under docs/.

The site is built once, with warnings as errors (a broken link, a missing reference or a page
that does not parse fails), then looked at in headless Chromium: the rendered DOM of the index,
the CLI reference and a notebook page, and a screenshot of each. The commands the README and
the pages show are parsed by the command's own parser here, and run, every one, by
tests/test_docs_commands.py.
"""

from __future__ import annotations

import dataclasses as dc
import html as html_text
import re
import shlex
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from conftest import ROOT
from test_help_examples import HELPS

from satfault_drake import cli
from satfault_drake.animate import CHROMIUM_FLAGS, find_chromium

pytestmark = pytest.mark.xdist_group("docs")

DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
README = ROOT / "README.md"
README_MAX_LINES = 200


def bash_blocks(path: Path) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def satfault_commands(path: Path) -> list[list[str]]:
    """Every `satfault ...` command of a file's bash blocks, as argument lists (comments cut,
    `&&` chains split)."""
    commands = []
    for block in bash_blocks(path):
        for line in block.splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words[-1:] == ["&"]:  # started in the background
                    words = words[:-1]
                if words and words[0].split("/")[-1] == "satfault":
                    commands.append(words[1:])
    return commands


@pytest.fixture(scope="module")
def html(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("docs") / "html"
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         str(DOCS), str(out)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-4000:]
    return out


def rendered(page: Path, tmp_path: Path) -> tuple[str, np.ndarray]:
    """The page's DOM after Chromium ran it, and a screenshot of it (RGB, 0-1)."""
    png = tmp_path / (page.stem + ".png")
    common = [find_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(
        [*common, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120
    ).stdout
    subprocess.run(
        [*common, "--window-size=1200,900", f"--screenshot={png}", page.as_uri()],
        capture_output=True, timeout=120,
    )  # fmt: skip
    assert png.is_file(), f"chromium wrote no screenshot of {page.name}"
    return dom, matplotlib.image.imread(png)[..., :3]


def assert_drawn(pixels: np.ndarray) -> None:
    """A page with text on it: neither blank nor one colour."""
    dark = (pixels.mean(axis=2) < 0.5).mean()
    assert 0.002 < dark < 0.6, f"{dark:.4f} of the pixels are dark"
    assert pixels.std() > 0.05


def test_the_readme_is_short_and_links_only_to_what_exists():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" not in target:
            assert (ROOT / target).exists(), target


def test_the_docs_build_strictly_and_render_in_a_browser(html, tmp_path):
    index, cli_page = html / "index.html", html / "cli.html"
    notebook = html / "notebooks" / "01_compose_the_diagram.html"
    dom, pixels = rendered(index, tmp_path)
    assert_drawn(pixels)
    for page in ("paper-runs", "scenarios", "cli", "api", "guarantees", "performance"):
        assert f'href="{page}.html"' in dom, page
    dom, pixels = rendered(cli_page, tmp_path)
    assert_drawn(pixels)
    for command in cli.make_parser()._subparsers._group_actions[0].choices:  # type: ignore[union-attr]
        assert f"satfault {command}" in dom, command
    assert "--set" in dom and "FIELD=VALUE" in dom
    shown = html_text.unescape(dom)
    for name, epilog in HELPS.items():  # every example line of every --help, as printed
        for line in epilog.splitlines()[1:]:
            assert line.strip().removesuffix("\\").strip() in shown, (name, line)
    dom, pixels = rendered(notebook, tmp_path)
    assert_drawn(pixels)
    assert "DiagramBuilder" in dom and "highlight-python" in dom  # its code cells


def _fields(cls: type, prefix: str = "") -> list[str]:
    from schema_doc import _dataclasses_in, _hints  # type: ignore[import-not-found]

    out = []
    for field in dc.fields(cls):
        dotted = f"{prefix}.{field.name}" if prefix else field.name
        out.append(dotted)
        for inner in _dataclasses_in(_hints(cls).get(field.name, field.type)):
            out += _fields(inner, dotted)
    return out


def test_the_scenario_reference_names_every_field_with_its_comment(html):
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        from schema_doc import field_comments  # type: ignore[import-not-found]

        from satfault_drake.scenario import RobotConfig, Scenario

        page = (html / "scenarios.html").read_text(encoding="utf-8")
        for dotted in _fields(Scenario):
            assert f">{dotted}<" in page, dotted
        assert "Not described in the schema" not in page
        comment = field_comments(RobotConfig)["urdf"]
        assert comment.split()[0] in page and len(comment) > 20
    finally:
        sys.path.remove(str(DOCS / "_ext"))


def test_every_command_shown_parses_and_writes_under_runs():
    parser = cli.make_parser()
    shown = {path: satfault_commands(path) for path in [README, *PAGES]}
    assert sum(map(len, shown.values())) >= 15
    for path, commands in shown.items():
        for words in commands:
            try:
                parser.parse_args(words)
            except SystemExit as exit_:  # --version, --help
                assert exit_.code == 0, (path.name, words)
            for option in ("--out", "--save-runs"):
                if option in words:
                    target = words[words.index(option) + 1]
                    assert target.startswith("runs/"), (path.name, words)


def test_the_python_quickstart_runs(tmp_path):
    text = README.read_text(encoding="utf-8")
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    # The quickstart as written, its run shortened through its own overrides.
    shortened = code.replace("overrides={", 'overrides={"duration": 0.5, ', 1)
    assert shortened != code
    result = subprocess.run(
        [sys.executable, "-c", shortened], cwd=tmp_path, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    status, mean_e = result.stdout.split()[-2:]
    assert status == "completed" and float(mean_e) > 0
    assert (tmp_path / "runs" / "fig3_u20" / "summary.json").is_file()
