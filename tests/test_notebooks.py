"""Execute every notebook in notebooks/ (CI size: JAXSPH_NOTEBOOK_SIZE=ci, the default).

Marked ``notebooks`` and excluded from the default run; CI runs ``python -m pytest -m notebooks``.
"""

import os
import time
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT = int(os.environ.get("JAXSPH_NOTEBOOK_CELL_TIMEOUT", "600"))


@pytest.mark.notebooks
def test_notebooks_exist():
    assert len(NOTEBOOKS) >= 5, NOTEBOOKS


@pytest.mark.notebooks
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    import nbclient  # test extra: a missing package fails, it does not skip
    import nbformat

    monkeypatch.setenv("JAXSPH_NOTEBOOK_SIZE", os.environ.get("JAXSPH_NOTEBOOK_SIZE", "ci"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:  # outputs are not committed; make sure a stray one is not a pass
        assert cell.get("outputs", []) == [], f"{path.name}: committed outputs"
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": tmp_path}}
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError naming the cell on any error
    print(f"{path.name}: {time.perf_counter() - start:.1f} s")
    keep = os.environ.get("JAXSPH_NOTEBOOK_OUTDIR")  # optional: keep the executed notebook
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, Path(keep) / path.name)
