"""Run directories and the command line: one run (:mod:`.run`), a batched sweep
(:mod:`.batched_run`), the choice between them and restart (:mod:`.launch`), run reports
(:mod:`.report`), the configuration reference (:mod:`.reference`) and ``jaxsph`` itself
(:mod:`.cli`).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
