"""Every notebook runs top to bottom (its cells assert the claims they make)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    # notebook 04's readings at 1 s keep its verdicts computed, and the suite short
    monkeypatch.setenv("ROBUST_CTRL_READINGS_DURATION", "1.0")
    # notebook 05's searches: few runs of 0.5 s keep every cell and the suite short
    monkeypatch.setenv("ROBUST_CTRL_ROBUSTNESS_BUDGET", "6")
    monkeypatch.setenv("ROBUST_CTRL_ROBUSTNESS_DURATION", "0.5")
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    ).execute()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None
