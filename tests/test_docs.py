"""The documentation site: its commands run, its generated parts are current, it builds strictly.

Pages named in ``RUN_PAGES`` mark every fenced block of commands with a comment just above it
(the legend is at the top of docs/getting-started.md):

- ``<!-- docs-test: run -->``: python blocks are executed in a fresh folder; console blocks run
  each ``$ `` line in bash and check the lines after it against its stdout (``...`` elides);
- ``<!-- docs-test: run models-only -->``: as ``run``, with msdpn_data, msdpn_bench, h5py, zarr
  and click made unimportable, as in a project that installed only msdpn-models;
- ``<!-- docs-test: file NAME -->``: the block is written to NAME for the blocks after it;
- ``<!-- docs-test: readme -->``: too slow for the suite; must be exactly a README command;
- ``<!-- docs-test: install [light] -->``: ``pip install`` of this repository's packages;
- ``<!-- docs-test: shown REASON -->``: shown, not run, because it cannot run here: recording on a
  robot, a download, a ROS node. The reason is required. Where later blocks need what such a
  block makes (a robot's recording), ``PAGE_FILES`` writes a stand-in into the folder first.

An unmarked command block fails the test, so nothing is skipped silently.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import struct
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import matplotlib.image as plt_image
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RUN_PAGES = ("getting-started.md", "plugins.md", "your-robot.md")
COMMAND_LANGS = {"python", "console", "bash", "sh", "shell"}
KINDS = {"run", "file", "readme", "install", "shown"}
#: What a project with only msdpn-core and msdpn-models installed does not have.
NOT_IN_MODELS_ONLY = ("msdpn_data", "msdpn_bench", "h5py", "zarr", "click")
LIGHT_FORBIDDEN = {"h5py", "zarr", "click", "msdpn-data", "msdpn-bench"}
MARKER = re.compile(r"^<!--\s*docs-test:\s*([a-z-]+)\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^```(\S*)\s*$")
#: Seconds a command may take: docs/your-robot.md's compare trains six small runs, minutes on a
#: shared 2-core machine.
COMMAND_TIMEOUT_S = 600


@dataclass(frozen=True)
class Block:
    """One fenced block of a page and the marker above it (``kind`` "" when unmarked)."""

    page: str
    line: int
    lang: str
    text: str
    kind: str
    arg: str

    @property
    def where(self) -> str:
        return f"docs/{self.page}:{self.line}"


def page_blocks(page: str) -> list[Block]:
    """The fenced blocks of ``docs/PAGE`` in order; a marker binds to the next fence across
    blank lines only."""
    lines = (DOCS / page).read_text().splitlines()
    blocks: list[Block] = []
    marker: tuple[str, str] | None = None
    i = 0
    while i < len(lines):
        line = lines[i]
        if m := MARKER.match(line):
            marker = (m.group(1), m.group(2))
        elif m := FENCE.match(line):
            end = next(j for j in range(i + 1, len(lines)) if lines[j].rstrip() == "```")
            kind, arg = marker or ("", "")
            blocks.append(Block(page, i + 1, m.group(1), "\n".join(lines[i + 1:end]) + "\n",
                                kind, arg))
            marker = None
            i = end
        elif line.strip():
            marker = None
        i += 1
    return blocks


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def load_script(name: str) -> ModuleType:
    """Import scripts/NAME.py (the scripts folder is not a package)."""
    spec = importlib.util.spec_from_file_location(f"docs_script_{name}", ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---- running the marked blocks --------------------------------------------------------------

_BLOCKER = """\
import importlib.abc as _abc, sys as _sys
class _NotInstalled(_abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ImportError(f"No module named {{name!r}} (a models-only project)")
        return None
_sys.meta_path.insert(0, _NotInstalled())
del _abc, _sys
"""


def _expected_line(pattern: str) -> re.Pattern[str]:
    return re.compile(".*".join(re.escape(part) for part in pattern.split("...")))


def check_output(expected: list[str], actual: str, where: str) -> None:
    """Each run of expected lines between ``...`` lines must match consecutive actual lines, in
    order; ``...`` inside a line matches anything; without a leading (trailing) ``...`` the
    first (last) line must match the start (end) of the output."""
    got = [line.rstrip() for line in actual.rstrip("\n").splitlines()]
    chunks: list[list[str]] = [[]]
    for line in expected:
        if line.strip() == "...":
            chunks.append([])
        else:
            chunks[-1].append(line.rstrip())
    anchored_start, anchored_end = bool(chunks[0]), bool(chunks[-1])
    pos = 0
    for k, chunk in enumerate(chunks):
        if not chunk:
            continue
        pats = [_expected_line(p) for p in chunk]
        starts = [pos] if (k == 0 and anchored_start) else range(pos, len(got) - len(chunk) + 1)
        if k == len(chunks) - 1 and anchored_end:
            starts = [s for s in starts if s == len(got) - len(chunk)]
        found = next((s for s in starts
                      if all(p.fullmatch(got[s + j]) for j, p in enumerate(pats))), None)
        assert found is not None, (
            f"{where}: expected output not found:\n" + "\n".join(chunk)
            + "\n--- actual stdout ---\n" + "\n".join(got))
        pos = found + len(chunk)


def _run(cmd: list[str] | str, cwd: Path, where: str, shell: bool = False) -> str:
    env = {**os.environ, "COLUMNS": "80", "NO_COLOR": "1"}
    proc = subprocess.run(cmd, cwd=cwd, shell=shell, executable="/bin/bash" if shell else None,
                          capture_output=True, text=True, env=env, timeout=COMMAND_TIMEOUT_S)
    assert proc.returncode == 0, (
        f"{where}: exit {proc.returncode}\n--- stdout ---\n{proc.stdout}\n--- stderr ---\n{proc.stderr}")
    return proc.stdout


def run_console(block: Block, cwd: Path) -> None:
    lines = block.text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith("$ ")]
    assert starts and starts[0] == 0, f"{block.where}: a console block starts with a '$ ' command"
    for k, i in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(lines)
        command = lines[i][2:]
        out = _run(command, cwd, f"{block.where}: {command}", shell=True)
        if end > i + 1:
            check_output(lines[i + 1:end], out, f"{block.where}: {command}")


def run_python(block: Block, cwd: Path) -> None:
    code = block.text
    if block.arg == "models-only":
        code = _BLOCKER.format(blocked=set(NOT_IN_MODELS_ONLY)) + code
    script = cwd / f"block_{block.line}.py"
    script.write_text(code)
    _run([sys.executable, str(script)], cwd, block.where)


def robot_recordings(cwd: Path) -> None:
    """What docs/your-robot.md's recording step (shown, not run) gives: ROS 1 bags recorded as a
    robot records them (msdpn_data.testing.recorded): a RealSense's JPEG colour through
    image_transport at 15 Hz, its aligned depth as compressedDepth, CameraInfo, ``/tf_static``,
    and a real 7.5 Hz Hokuyo's scans (a third of the committed excerpt's 24 each): two to train
    on, one to test on."""
    from msdpn_data.testing import bags, recorded

    excerpt = ROOT / "packages" / "msdpn-data" / "tests" / "data" / bags.HOKUYO_EXCERPT
    for name, scans in (("lab-01", slice(0, 8)), ("lab-02", slice(8, 16)), ("hall-01", slice(16, 24))):
        recorded.write_recording(cwd / f"{name}.bag", excerpt, scans=scans)


#: Files a page's shown-only blocks would have made, written into its folder before it runs.
PAGE_FILES = {"your-robot.md": robot_recordings}


def run_page(page: str, cwd: Path) -> int:
    """Run the page's run and file blocks in order in ``cwd``; returns how many ran."""
    # commands are written as the README leaves them: relative to a folder holding .venv
    (cwd / ".venv").symlink_to(Path(sys.prefix), target_is_directory=True)
    if page in PAGE_FILES:
        PAGE_FILES[page](cwd)
    ran = 0
    for block in page_blocks(page):
        if block.kind == "file":
            (cwd / block.arg).write_text(block.text)
        elif block.kind == "run" and block.lang == "python":
            run_python(block, cwd)
            ran += 1
        elif block.kind == "run":
            assert block.lang == "console", f"{block.where}: run blocks are python or console"
            run_console(block, cwd)
            ran += 1
    return ran


@pytest.mark.parametrize("page", RUN_PAGES)
def test_every_command_block_is_marked(page: str) -> None:
    for block in page_blocks(page):
        if block.lang in COMMAND_LANGS:
            assert block.kind, f"{block.where}: a ```{block.lang} block without a docs-test marker"
        if block.kind:
            assert block.kind in KINDS, f"{block.where}: unknown marker docs-test: {block.kind}"
        if block.kind == "run":
            assert block.arg in ("", "models-only"), f"{block.where}: run takes no {block.arg!r}"
        if block.kind == "file":
            assert re.fullmatch(r"[\w.-]+", block.arg), f"{block.where}: file needs a plain NAME"
        if block.kind == "shown":
            assert block.arg, f"{block.where}: shown needs a reason (why it cannot run here)"


@pytest.mark.parametrize("page", [pytest.param(p, marks=pytest.mark.slow) if p == "your-robot.md" else p
                                  for p in RUN_PAGES])  # your-robot.md trains, exports and predicts
def test_page_commands_run(page: str, tmp_path: Path) -> None:
    assert run_page(page, tmp_path) > 0, f"docs/{page}: no docs-test: run block"


def test_readme_blocks_are_exactly_the_readme_commands() -> None:
    readme = readme_commands()
    shown = [b.text.strip() for p in RUN_PAGES for b in page_blocks(p) if b.kind == "readme"]
    for text in shown:
        assert text in readme, f"a docs-test: readme block is not a README command:\n{text}"
    started = [b.text.strip() for b in page_blocks("getting-started.md") if b.kind == "readme"]
    assert started == readme, "getting-started.md must show the README's two commands, in order"


def _pip_install_paths(block: Block) -> list[Path]:
    paths: list[Path] = []
    for line in block.text.splitlines():
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        assert words[:2] == ["pip", "install"], f"{block.where}: not a pip install: {line}"
        paths += [ROOT / w for w in words[2:] if not w.startswith("-")]
    assert paths, f"{block.where}: installs nothing"
    return paths


@pytest.mark.parametrize("page", RUN_PAGES)
def test_install_blocks_name_this_repositorys_packages(page: str) -> None:
    for block in (b for b in page_blocks(page) if b.kind == "install"):
        for path in _pip_install_paths(block):
            pyproject = path / "pyproject.toml"
            assert pyproject.is_file(), f"{block.where}: {path} is not a package of this repository"
            project = tomllib.loads(pyproject.read_text())["project"]
            # installed here, so what the page tells users to install is what the tests use
            importlib.metadata.version(project["name"])
            if block.arg == "light":
                names = {re.split(r"[\s<>=!~\[;]", d, maxsplit=1)[0].lower()
                         for d in project.get("dependencies", [])}
                assert not names & LIGHT_FORBIDDEN, (
                    f"{block.where}: {project['name']} pulls in {sorted(names & LIGHT_FORBIDDEN)}")


def test_prediction_snippet_is_ten_lines() -> None:
    (snippet,) = [b for b in page_blocks("getting-started.md") if b.arg == "models-only"]
    code = [line for line in snippet.text.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    assert len(code) <= 10, f"{snippet.where}: {len(code)} lines; the page promises ten"
    assert "create_model" in snippet.text and "reference_depth" in snippet.text


# ---- generated content -----------------------------------------------------------------------


def test_profile_table_is_what_msdpn_bench_profile_gives() -> None:
    script = load_script("docs_profile")
    assert script.OUT.read_text() == script.render(), (
        "docs/models/profile.md is stale: run .venv/bin/python scripts/docs_profile.py")


def test_profile_table_covers_every_builtin_model() -> None:
    import msdpn_models

    (builtin,) = [p for p in msdpn_models.plugin_report().plugins if p.distribution == "msdpn-models"]
    script = load_script("docs_profile")
    assert {name for name, _ in script.ROWS} == set(builtin.models)
    for name in builtin.models:  # every model card shows its generated table
        assert f'--8<-- "models/profile.md:{name}"' in (DOCS / "models" / f"{name}.md").read_text()


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_figures_regenerate_from_the_synthetic_data(tmp_path: Path) -> None:
    written = load_script("docs_figures").generate(tmp_path)
    committed = sorted(p.name for p in (DOCS / "img").glob("*.png"))
    assert sorted(p.name for p in written) == committed, (
        "docs/img/ differs from what scripts/docs_figures.py writes: run it")
    for path in written:
        committed_png = DOCS / "img" / path.name
        assert _png_size(path) == _png_size(committed_png), (
            f"docs/img/{path.name} has another size than scripts/docs_figures.py draws: run it")
        # the same picture, allowing for another matplotlib's anti-aliasing and fonts
        diff = np.abs(plt_image.imread(path) - plt_image.imread(committed_png)).mean()
        assert diff < 0.01, f"docs/img/{path.name} is stale (mean difference {diff:.3f}): run scripts/docs_figures.py"
    pages = "\n".join(p.read_text() for p in DOCS.rglob("*.md"))
    for name in committed:
        assert f"img/{name}" in pages, f"docs/img/{name} is shown on no page"


def test_learning_curves_redraw_from_their_json(tmp_path: Path) -> None:
    folder = DOCS / "results" / "learning-curves"
    written = load_script("docs_figures").learning_curves(folder, tmp_path)
    committed = sorted(folder.glob("*.png"))
    assert [p.name for p in written] == [p.name for p in committed], (
        "docs/results/learning-curves/ differs from what scripts/docs_figures.py --results draws: run it")
    for path, mine in zip(committed, written, strict=True):
        assert _png_size(path) == _png_size(mine), f"{path.name}: another size than its JSON draws"
        diff = np.abs(plt_image.imread(path) - plt_image.imread(mine)).mean()
        assert diff < 0.01, f"{path.name} is stale (mean difference {diff:.3f}): run scripts/docs_figures.py --results"


# ---- the site --------------------------------------------------------------------------------


def _nav_pages(entries: list) -> list[str]:
    pages: list[str] = []
    for entry in entries:
        values = entry.values() if isinstance(entry, dict) else [entry]
        for value in values:
            pages += _nav_pages(value) if isinstance(value, list) else [value]
    return pages


def test_every_page_is_in_the_nav_and_every_nav_entry_exists() -> None:
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    nav = _nav_pages(config["nav"])
    files = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    assert sorted(set(files) - set(nav)) == [], "pages missing from mkdocs.yml's nav"
    assert sorted(set(nav) - set(files)) == [], "nav entries without a page"
    assert len(nav) == len(set(nav)), "a page is in the nav twice"


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    mkdocs = Path(sys.executable).with_name("mkdocs")
    proc = subprocess.run([str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stderr[-6000:]
    assert (tmp_path / "site" / "getting-started" / "index.html").is_file()
