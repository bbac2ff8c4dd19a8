"""notebooks/explore.ipynb runs top to bottom on a real kernel, and is committed without outputs."""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "explore.ipynb"


def test_committed_without_outputs() -> None:
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code
    assert all(not cell.outputs and cell.execution_count is None for cell in code)


def test_python3_kernel_is_this_interpreter() -> None:
    """ipykernel's own spec ('python3') runs the interpreter of the tests, also on a
    clean machine without `python -m ipykernel install`."""
    try:
        spec = KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        pytest.fail("no python3 kernel: is ipykernel installed in this environment?")
    assert (
        spec.argv[0] in ("python", sys.executable)
        or Path(spec.argv[0]).resolve() == Path(sys.executable).resolve()
    )


def test_notebook_runs(tmp_path: Path) -> None:
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(
        notebook,
        kernel_name="python3",
        timeout=300,
        allow_errors=False,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    kinds = {key for o in outputs for key in o.get("data", {})}
    assert "text/html" in kinds  # the KB and the query results render as HTML
    assert "image/png" in kinds  # the figures render
    text = "".join(o.get("text", "") for o in outputs)
    assert "write something down" in text
    assert not any(o.get("output_type") == "error" for o in outputs)
