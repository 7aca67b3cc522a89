"""Attributes of a package imported on first use, so that importing a package is cheap."""

from __future__ import annotations

import importlib
import sys


def lazy_attributes(package: str, names: dict[str, str] | None = None):
    """A module-level ``__getattr__`` for ``package``: a name of ``names`` (name -> the module
    that defines it) or any submodule of ``package`` is imported when first read, then kept in
    the package's namespace. So ``import jaxsph`` (and the command line's argument checks) do
    not load JAX until something needs it, and ``jaxsph.engine.step`` works after
    ``import jaxsph``."""
    names = names or {}

    def __getattr__(name: str):
        if name in names:
            value = getattr(importlib.import_module(names[name]), name)
        elif name.startswith("_"):
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        else:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as err:
                if err.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        setattr(sys.modules[package], name, value)
        return value

    return __getattr__


__all__ = ["lazy_attributes"]
