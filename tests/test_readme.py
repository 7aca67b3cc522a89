"""Every Python example in README.md runs as written (in a fresh interpreter, as a user would).

Marked ``notebooks`` with the notebooks: CI runs them as its own step (``pytest -m notebooks``).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
# an example that continues the one before it (it uses names defined there) starts with the
# comment "# continues ..."; it runs after the blocks it continues
STANDALONE = [i for i, b in enumerate(BLOCKS) if not b.lstrip().startswith("# continues")]


def _program(i: int) -> str:
    start = max(j for j in STANDALONE if j <= i)
    return "\n".join(BLOCKS[start : i + 1])


def _python(program: str, cwd):
    """``program`` in a fresh interpreter in ``cwd``, as a user would run it."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-c", program], cwd=cwd, capture_output=True, text=True, timeout=1800,
        env=env,
    )  # fmt: skip


@pytest.mark.notebooks
def test_readme_has_examples():
    assert len(BLOCKS) >= 3 and STANDALONE and STANDALONE[0] == 0


@pytest.mark.notebooks
@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_example_runs(i, tmp_path):
    done = _python(_program(i), tmp_path)
    assert done.returncode == 0, f"README example {i} failed:\n{done.stderr[-3000:]}"


@pytest.mark.notebooks
def test_package_docstring_example_runs(tmp_path):
    """The example at the top of ``jaxsph/__init__.py`` (what ``help(jaxsph)`` shows)."""
    import jaxsph

    text = jaxsph.__doc__.split("::\n", 1)[1]
    block = []
    for line in text.splitlines()[1:]:
        if line and not line.startswith("    "):
            break
        block.append(line[4:])
    program = "\n".join(block)
    assert "setup_scene" in program and "run_scene" in program
    done = _python(program, tmp_path)
    assert done.returncode == 0, f"the package example failed:\n{done.stderr[-3000:]}"
    assert (tmp_path / "runs" / "sd" / "snapshot_0001.hdf5").is_file()
