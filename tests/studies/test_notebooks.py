"""The plotting notebooks run headless on the committed results, so they cannot rot."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "studies" / "notebooks").glob("*.ipynb"))
RESULTS = Path(__file__).resolve().parents[2] / "results"


@pytest.mark.skipif(not list(RESULTS.glob("*/summary.csv")), reason="no committed results yet")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path):
    notebook = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in notebook.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert any(o.get("output_type") == "display_data" for c in notebook.cells for o in c.get("outputs", []))


def test_there_is_a_notebook():
    assert NOTEBOOKS
