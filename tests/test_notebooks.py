"""Every notebook runs top to bottom (its cells assert the claims they make).

They run in place, as a reader runs them (in ``notebooks/``): what they write
must land in a folder git ignores, a second run must not trip over the first
one's files, and their outputs must hold no link to a server that is gone.
"""

import json
import re
import shutil
import subprocess
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: A link to a local server: dead once the notebook's kernel has ended.
LOCAL_LINK = re.compile(
    r"(https?|wss?)://(127\.0\.0\.1|localhost)(:\d+)?|\blocalhost:\d+"
)
#: Run twice in a row: the notebooks that write files (a second run must
#: replace them, not refuse to).
TWICE = ("03_your_robot",)


def untracked(paths):
    """Untracked files git does not ignore, under ``paths`` of the repository.

    None when this is no git checkout (an unpacked sdist).
    """
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return None
    listed = subprocess.run(
        [
            "git",
            "-C",
            str(ROOT),
            "ls-files",
            "--others",
            "--exclude-standard",
            "--",
            *paths,
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return set(listed.splitlines())


def root_and_notebook_files():
    """What a notebook run could leave: files in notebooks/ and at the top."""
    found = untracked(["notebooks"])
    top = untracked([":(glob)*"])
    return None if found is None or top is None else found | top


def links_in_outputs(notebook):
    """Every local-server link in the notebook's saved outputs."""
    found = []
    for cell in notebook.cells:
        for output in cell.get("outputs", []):
            text = json.dumps(output)
            found += [m.group(0) for m in LOCAL_LINK.finditer(text)]
    return found


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3


def test_the_link_pattern_finds_what_meshcat_printed():
    printed = {
        "output_type": "stream",
        "name": "stdout",
        "text": "You can open the visualizer by visiting the following URL:\n"
        "http://127.0.0.1:7000/static/\n",
    }
    notebook = nbformat.v4.new_notebook()
    notebook.cells.append(nbformat.v4.new_code_cell(outputs=[printed]))
    assert links_in_outputs(notebook) == ["http://127.0.0.1:7000"]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_place(path, monkeypatch):
    # notebook 04's readings at 1 s keep its verdicts computed, and the suite short
    monkeypatch.setenv("ROBUST_CTRL_READINGS_DURATION", "1.0")
    # notebook 05's searches: few runs of 0.5 s keep every cell and the suite short
    monkeypatch.setenv("ROBUST_CTRL_ROBUSTNESS_BUDGET", "6")
    monkeypatch.setenv("ROBUST_CTRL_ROBUSTNESS_DURATION", "0.5")
    before = root_and_notebook_files()
    for _ in range(2 if path.stem in TWICE else 1):
        notebook = nbformat.read(path, as_version=4)
        NotebookClient(
            notebook,
            timeout=600,
            kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        ).execute()
        # replays are embedded pages, and meshcat's printed link is gone
        assert links_in_outputs(notebook) == []
    after = root_and_notebook_files()
    if before is not None and after is not None:
        # other untracked files may come and go meanwhile: only new ones count
        assert sorted(after - before) == [], "written outside an ignored folder"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_saved_notebook_holds_no_link_to_a_server(path):
    assert links_in_outputs(nbformat.read(path, as_version=4)) == []
