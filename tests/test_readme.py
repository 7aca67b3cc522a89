"""Every Python example in README.md runs as written (in a fresh interpreter, as a user would).

Marked ``notebooks`` with the notebooks: CI runs them as its own step (``pytest -m notebooks``).
"""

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


@pytest.mark.notebooks
def test_readme_has_examples():
    assert len(BLOCKS) >= 3 and STANDALONE and STANDALONE[0] == 0


@pytest.mark.notebooks
@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_example_runs(i, tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", _program(i)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=1800,
        env={**__import__("os").environ, "MPLBACKEND": "Agg"},
    )
    assert done.returncode == 0, f"README example {i} failed:\n{done.stderr[-3000:]}"
