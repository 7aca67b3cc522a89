"""The engine: one KDK step from the enabled terms (:mod:`.step`), the chunked ``lax.scan``
(:mod:`.scan`), the host loop shared by single runs and ensembles (:mod:`.host_loop`), the
compiled single run (:mod:`.simulation`) and vmapped ensemble (:mod:`.ensemble`), list sizing
(:mod:`.sizing`), the memory guard (:mod:`.memory`), failure codes (:mod:`.errors`), restart
from a checkpoint (:mod:`.restore`) and the pure differentiable run (:mod:`.differentiable`).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
