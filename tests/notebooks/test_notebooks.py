"""Execute every notebook in quick mode, so that they never rot (they use the public API only).

Also: quick mode is what a student gets without setting anything, each notebook says so, and the
executed HTML copies in docs/notebooks/ exist, stay small and match the notebooks' cells.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
HTML_DIR = ROOT / "docs" / "notebooks"
HTML_LIMIT = 1536 * 1024  # bytes; images of at least 160x120 at 72 dpi (the largest page, 03, is about 1.3 MB)


def test_notebooks_exist():
    assert {p.name for p in NOTEBOOKS} >= {
        "01_monte_carlo_and_ao.ipynb", "02_sample_patterns.ipynb", "03_light_sampling.ipynb",
        "04_variance_and_fireflies.ipynb", "05_denoising.ipynb",
    }


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRT_QUICK", "1")  # quick is the default too; the test does not rely on it
    monkeypatch.setenv("TORCHRT_CACHE", str(tmp_path))
    monkeypatch.setenv("TORCHRT_COMPILE", "0")  # notebooks run in fresh kernels: a cold compile would dominate
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "the notebook should draw pictures"


def _first_code_cell(path: Path) -> str:
    return next(c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_quick_mode_is_the_default(path, monkeypatch):
    # Run the notebook's set-up cell as the kernel would: unset means quick, only TORCHRT_QUICK=0 means full.
    monkeypatch.setenv("MPLBACKEND", "Agg")
    source = _first_code_cell(path)
    modes = {}
    for value in (None, "1", "0", "yes"):
        if value is None:
            monkeypatch.delenv("TORCHRT_QUICK", raising=False)
        else:
            monkeypatch.setenv("TORCHRT_QUICK", value)
        scope: dict[str, object] = {}
        exec(compile(source, str(path), "exec"), scope)
        modes[value] = scope["QUICK"]
    assert modes == {None: True, "1": True, "0": False, "yes": True}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_first_cell_says_how_it_runs(path):
    first = nbformat.read(path, as_version=4).cells[0]
    assert first.cell_type == "markdown"
    assert "Quick mode is the default" in first.source and "`TORCHRT_QUICK=0`" in first.source
    assert f"docs/notebooks/{path.stem}.html" in first.source


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_html_copy_is_published_small_and_current(path):
    html_path = HTML_DIR / f"{path.stem}.html"
    assert html_path.is_file(), "run `make notebooks-html`"
    html = html_path.read_text(encoding="utf-8")
    assert html_path.stat().st_size < HTML_LIMIT
    nb = nbformat.read(path, as_version=4)
    title = nb.cells[0].source.splitlines()[0].lstrip("# ")
    assert f"<title>{title}</title>" in html
    # One rendered cell per notebook cell, figures included, no failed cell: the copy is of this notebook.
    assert len(re.findall(r'class="cell border-box-sizing code_cell', html)) == sum(
        c.cell_type == "code" for c in nb.cells
    )
    assert len(re.findall(r'class="cell border-box-sizing text_cell', html)) == sum(
        c.cell_type == "markdown" for c in nb.cells
    )
    assert html.count("data:image/png;base64,") >= 1
    assert "output_error" not in html
    assert 'href="../docs/notebooks/' not in html  # the self-link is rewritten for the page's own folder


def test_html_export_of_a_small_notebook(tmp_path):
    pytest.importorskip("nbconvert")
    spec = importlib.util.spec_from_file_location("make_notebooks_html", ROOT / "scripts" / "make_notebooks_html.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A tiny page\n\n[me](../docs/notebooks/tiny.html)"),
        nbformat.v4.new_code_cell(
            "import os\nimport matplotlib.pyplot as plt\nplt.plot([0, 1]); print(os.environ['TORCHRT_QUICK'])"
        ),
    ]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    src = tmp_path / "tiny.ipynb"
    nbformat.write(nb, src)
    dest = module.export(src, out_dir=tmp_path / "html", work=tmp_path / "work", timeout=120)
    html = dest.read_text(encoding="utf-8")
    assert dest.name == "tiny.html" and "<title>A tiny page</title>" in html
    assert "data:image/png;base64," in html and 'href="tiny.html"' in html
    assert re.search(r"<pre>\s*1\s*</pre>", html), "the notebook ran in quick mode"
    assert len(html) < 40_000  # no 270 KB stylesheet
