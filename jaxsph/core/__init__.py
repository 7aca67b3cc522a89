"""The types and primitives every layer shares: the particle state pytree (:mod:`.state`),
branches that stay branches under ``vmap`` (:mod:`.batching`) and lazy attributes (:mod:`.lazy`).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
