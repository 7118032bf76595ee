"""The manuals in docs/ and the examples' READMEs (examples/**/*.md) hold up: every fenced
Python block compiles, the runnable ones run as written, and every relative link of the README,
the manuals, the examples' and the studies' READMEs and the results index points at a file that
exists.

A block fenced as ```python runs, in a fresh interpreter with the repository on PYTHONPATH: a
manual's in a temporary directory, an example's in the repository root (its paths, such as
examples/hands/robotiq_2f85.json, are relative to it); one fenced as ```python no-run (it needs
the user's own images, arrays or files) is only compiled. The README's blocks are tested alike
in test_readme.py.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted((ROOT / "docs").glob("*.md"))
EXAMPLES = sorted((ROOT / "examples").glob("**/*.md"))
LINKED = [ROOT / "README.md", *DOCS, *EXAMPLES]
LINKED += [
    ROOT / "benchmarks" / "studies" / "README.md",
    ROOT / "benchmarks" / "results" / "README.md",
]
FENCE = re.compile(r"^```(python[^\n]*)\n(.*?)^```", flags=re.S | re.M)
RUN_TIMEOUT_S = 600


def python_blocks(text: str) -> list[tuple[str, str]]:
    """(info string, body) of every fenced block whose info string starts with "python"."""
    return [(info.strip(), body) for info, body in FENCE.findall(text)]


def runnable(info: str) -> bool:
    """Whether a block with this info string is run (```python) or only compiled."""
    if info not in ("python", "python no-run"):
        raise ValueError(f"unknown fence {info!r}: use ```python or ```python no-run")
    return info == "python"


def run_block(body: str, folder: Path, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run `body` as a script written to `folder`, in the working directory `cwd` (default
    `folder`), with `folder` and the repository first on PYTHONPATH."""
    (folder / "block.py").write_text(body)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), str(ROOT)])}
    return subprocess.run(
        [sys.executable, str(folder / "block.py")],
        cwd=cwd or folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )


def _doc_blocks() -> list[tuple[str, int, str, str]]:
    """(name relative to the repository, block index, info string, body) of every Python block
    of the manuals and the examples' READMEs."""
    return [
        (str(path.relative_to(ROOT)), i, info, body)
        for path in [*DOCS, *EXAMPLES]
        for i, (info, body) in enumerate(python_blocks(path.read_text()))
    ]


DOC_BLOCKS = _doc_blocks()


def test_the_manuals_hold_python_blocks_that_run():
    assert {"environment.md", "agent.md", "benchmarks.md"} <= {p.name for p in DOCS}
    assert sum(runnable(info) for _, _, info, _ in DOC_BLOCKS) >= 5
    assert any(n == "examples/hands/README.md" and runnable(i) for n, _, i, _ in DOC_BLOCKS)


@pytest.mark.parametrize(
    "name,index,info,body", DOC_BLOCKS, ids=[f"{n}[{i}]" for n, i, _, _ in DOC_BLOCKS]
)
def test_every_docs_block_compiles(name: str, index: int, info: str, body: str):
    runnable(info)  # the fence is one of the two kinds
    compile(body, f"{name}[{index}]", "exec")


@pytest.mark.parametrize(
    "name,index,body",
    [(n, i, b) for n, i, info, b in DOC_BLOCKS if runnable(info)],
    ids=[f"{n}[{i}]" for n, i, info, _ in DOC_BLOCKS if runnable(info)],
)
def test_the_runnable_docs_blocks_run(name: str, index: int, body: str, tmp_path: Path):
    done = run_block(body, tmp_path, cwd=ROOT if name.startswith("examples/") else None)
    assert done.returncode == 0, (name, index, done.stderr[-3000:])


LINK = re.compile(r"\]\(([^)\s]+)\)")


def relative_links(path: Path) -> list[str]:
    """The relative targets of a Markdown file's links, without their #anchors."""
    targets = [t.split("#")[0] for t in LINK.findall(path.read_text())]
    return [t for t in targets if t and not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("path", LINKED, ids=[str(p.relative_to(ROOT)) for p in LINKED])
def test_every_relative_link_resolves(path: Path):
    missing = [t for t in relative_links(path) if not (path.parent / t).exists()]
    assert not missing, missing


def test_the_licence_and_citation_files_say_what_the_package_declares():
    licence = (ROOT / "LICENSE").read_text()
    assert "Apache License\n                           Version 2.0, January 2004" in licence
    assert "Copyright 2026 the rgbgrasp authors" in licence
    assert 'license = { text = "Apache-2.0" }' in (ROOT / "pyproject.toml").read_text()
    citation = (ROOT / "CITATION.cff").read_text()
    assert citation.startswith("cff-version: 1.2.0\n")
    assert re.search(r"^license: Apache-2\.0$", citation, flags=re.M)
    assert re.search(r"^preferred-citation:\n  type: article$", citation, flags=re.M)
    assert (
        "2311.16592" in citation and "arxiv.org/abs/2311.16592" in (ROOT / "README.md").read_text()
    )
