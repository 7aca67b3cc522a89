"""Print the project's and its tests' requirements except JAX itself (one line), for
installing next to a CUDA JAX that must not be replaced (benchmarks/gpu_run.sh)."""

import re
import tomllib
from pathlib import Path

project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
reqs = project["dependencies"] + project.get("optional-dependencies", {}).get("test", [])
print(" ".join(r for r in reqs if not re.match(r"jax(lib)?([<>=!~\[ ;]|$)", r)))
