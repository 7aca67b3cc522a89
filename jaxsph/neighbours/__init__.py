"""Neighbour search and lists: the cell search, whose memory grows linearly in N
(:mod:`.cell_search`), one-level lists filled from it (:mod:`.cell_fill`), the two-level lists
and their builder (:mod:`.lists`), the row-block plan (:mod:`.block_plan`) and the pair list
the physics loops over (:mod:`.pairs`).
"""

from jaxsph.core.lazy import lazy_attributes

__getattr__ = lazy_attributes(__name__)
