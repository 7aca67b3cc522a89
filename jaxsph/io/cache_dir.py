"""Where jaxsph caches what it builds once: relaxed glasses and compiled programs."""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """``$JAXSPH_CACHE_DIR`` if set, else ``~/.cache/jaxsph``."""
    env = os.environ.get("JAXSPH_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxsph"
