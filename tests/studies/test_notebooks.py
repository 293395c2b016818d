"""The plotting notebooks run headless on the committed results, so they cannot rot."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "studies" / "notebooks").glob("*.ipynb"))
RESULTS = Path(__file__).resolve().parents[2] / "results"
needs_results = pytest.mark.skipif(not list(RESULTS.glob("*/summary.csv")), reason="no committed results yet")


@needs_results
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes_and_shows_its_figures(path):
    notebook = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for c in notebook.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    # A figure shown without an image format (Agg, no inline backend) is only "<Figure size ...>" text.
    assert any("image/png" in o.get("data", {}) for o in outputs), "the notebook shows no image"


def test_there_is_a_notebook():
    assert NOTEBOOKS


@needs_results
def test_the_results_search_finds_the_repository_folder_from_the_notebooks_folder():
    from studies.figures import find_results

    assert find_results(NOTEBOOKS[0].parent) == RESULTS


def test_the_results_search_ends_with_a_clear_error_outside_the_repository(tmp_path, monkeypatch):
    from studies.figures import find_results

    monkeypatch.chdir(tmp_path)  # pytest's temporary folders lie outside the repository
    with pytest.raises(FileNotFoundError, match="no results/ folder in .* or any folder above it; run the notebook"):
        find_results()
