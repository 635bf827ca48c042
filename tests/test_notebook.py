"""examples/tutorial.ipynb runs from top to bottom in a fresh kernel (so it cannot rot)."""
import os
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tutorial.ipynb"


def test_tutorial_notebook_executes():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # The kernel imports this checkout's drakevs (a test run's PYTHONPATH, else the repository root).
    root = str(NOTEBOOK.parents[1])
    path = os.environ.get("PYTHONPATH", "")
    env_path = root if not path else f"{path}{os.pathsep}{root}"
    os.environ["PYTHONPATH"], saved = env_path, path
    try:
        client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                         resources={"metadata": {"path": str(NOTEBOOK.parent)}})
        client.execute()
    finally:
        os.environ["PYTHONPATH"] = saved
    outputs = "".join(o.get("text", "") for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs)
    assert "converged" in outputs and "mean pixel error after 10 s" in outputs
    errors = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs if o.output_type == "error"]
    assert not errors
