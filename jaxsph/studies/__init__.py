"""Studies over many runs: optax fits of parameters to observables (:mod:`.fitting`) and the
error against run time (:mod:`.accuracy`).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
