"""Execute every notebook in quick mode, so that they never rot (they use the public API only)."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))


def test_notebooks_exist():
    assert {p.name for p in NOTEBOOKS} >= {
        "01_monte_carlo_and_ao.ipynb", "02_sample_patterns.ipynb", "03_light_sampling.ipynb",
        "04_variance_and_fireflies.ipynb", "05_denoising.ipynb",
    }


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRT_QUICK", "1")
    monkeypatch.setenv("TORCHRT_CACHE", str(tmp_path))
    monkeypatch.setenv("TORCHRT_COMPILE", "0")  # notebooks run in fresh kernels: a cold compile would dominate
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "the notebook should draw pictures"
