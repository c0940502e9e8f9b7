"""Execute every notebook in quick mode and write an HTML copy with its outputs to docs/notebooks/.

`make notebooks-html` runs this. Readers who have not installed anything see the figures there.
The notebooks run with TORCHRT_QUICK=1 (quick mode's sample counts), TORCHRT_FIGURE_MIN_RES=160x120
(every image scaled up to at least 160x120, aspect kept: `torchrt.study.notebook_mode`) and
TORCHRT_COMPILE=0 in a scratch folder under out/
(its reference cache is kept between runs, so a rebuild only re-renders the 1-spp images), and
the cache path the notebooks print is relative, so the pages name no local folder. Needs
nbconvert (the `docs` extra).

    python scripts/make_notebooks_html.py [notebooks/02_sample_patterns.ipynb ...]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbconvert import HTMLExporter
from pygments.formatters import HtmlFormatter

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "out" / "notebooks-html"  # the kernels' working folder; the cache lives inside it
OUT = ROOT / "docs" / "notebooks"
FIGURE_MIN_RES = "160x120"

# nbconvert's own page styles weigh about 270 KB; these few rules are enough for a readable page.
CSS = """
body { max-width: 1100px; margin: 2em auto; padding: 0 1em; font: 15px/1.5 system-ui, sans-serif; color: #222; }
.prompt { display: none; }
.input_area, .output_text pre, .output_stream pre { overflow-x: auto; }
.input_area { background: #f6f8fa; border: 1px solid #ddd; border-radius: 4px; margin: 0.6em 0; }
.input_area pre { margin: 0; padding: 0.6em; font-size: 13px; }
.output_area pre { margin: 0.3em 0; padding: 0 0.6em; font-size: 13px; }
.output_area img { max-width: 100%; height: auto; }
.output_stderr { display: none; }
table { border-collapse: collapse; font-size: 13px; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; vertical-align: top; }
code { background: #f3f3f3; padding: 0 0.2em; border-radius: 3px; }
a.anchor-link { display: none; }
"""


def machine() -> str:
    """The CPU model and core count, for the build-time note."""
    info = Path("/proc/cpuinfo")
    lines = info.read_text().splitlines() if info.is_file() else []
    model = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown CPU")
    return f"{model}, {os.cpu_count()} cores"


def page(title: str, body: str) -> str:
    """A standalone HTML page around nbconvert's ``basic`` cell markup, with small inline styles."""
    style = CSS + HtmlFormatter().get_style_defs(".highlight")
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{title}</title>\n'
            f"<style>{style}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")  # fmt: skip


def export(path: Path, out_dir: Path = OUT, work: Path = WORK, timeout: int = 900) -> Path:
    """Execute ``path`` in quick mode and write ``out_dir/<stem>.html``; return the HTML path."""
    env = {"TORCHRT_QUICK": "1", "TORCHRT_FIGURE_MIN_RES": FIGURE_MIN_RES, "TORCHRT_COMPILE": "0",
           "TORCHRT_CACHE": "cache",
           "MPLBACKEND": "module://matplotlib_inline.backend_inline"}  # inline figures whatever the shell says
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    t0 = time.perf_counter()
    try:
        work.mkdir(parents=True, exist_ok=True)
        nb = nbformat.read(path, as_version=4)
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(work)}})
        client.execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    if errors:
        raise RuntimeError(f"{path.name}: a cell failed: {errors[0].get('ename')}: {errors[0].get('evalue')}")
    seconds = time.perf_counter() - t0
    body, _ = HTMLExporter(template_name="basic").from_notebook_node(nb)
    body = (f"<p><em>Executed by scripts/make_notebooks_html.py in {seconds:.0f} s on {machine()} (quick mode, "
            f"images at least {FIGURE_MIN_RES}).</em></p>\n" + body)
    # The first cell links the executed copy as seen from notebooks/; on the page itself it is beside it.
    body = body.replace('href="../docs/notebooks/', 'href="')
    title = next((c.source.splitlines()[0].lstrip("# ") for c in nb.cells if c.cell_type == "markdown"), path.stem)
    html = page(title, body)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{path.stem}.html"
    dest.write_text(html, encoding="utf-8")
    return dest


if __name__ == "__main__":
    paths = [Path(p).resolve() for p in sys.argv[1:]] or sorted((ROOT / "notebooks").glob("*.ipynb"))
    for p in paths:
        t0 = time.perf_counter()
        dest = export(p)
        print(f"{dest.relative_to(ROOT)}: {dest.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - t0:.0f} s")
