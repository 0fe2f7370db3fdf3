"""The demo notebook runs top to bottom (at a short simulated duration)."""

import nbformat
from nbclient import NotebookClient

from fusion_systems.paths import PROJECT_ROOT

NOTEBOOK = PROJECT_ROOT / "notebooks" / "fusion_demo.ipynb"


def test_demo_notebook_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("FUSION_NOTEBOOK_TEST", "1")
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "meshcat")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(notebook, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code"
               for o in cell.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2  # the pose-error plot and the diagram
    summary = next(o for o in outputs if o.output_type == "execute_result")
    assert "'success'" in summary["data"]["text/plain"]
