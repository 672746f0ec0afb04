"""The newcomer's notebook (notebooks/quickstart.ipynb) executed top to bottom in a real Jupyter
kernel (nbclient + ipykernel): any error in any cell fails the test, and the figures it promises
are drawn."""
from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "quickstart.ipynb"


@pytest.mark.slow
def test_the_notebook_runs_top_to_bottom(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()     # raises CellExecutionError naming the cell on any error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(figures) >= 3                                    # one run, the rerun, the ensemble's spread
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "<Ensemble 16 runs (16 ok, 0 failed)" in text and "conventional" in text
    assert not list(tmp_path.iterdir())                         # the notebook writes no file
