"""Host-side planning of the neighbour list's row blocks from the sorted neighbour counts.

See :mod:`jaxsph.neighbours.lists` for the layout; this module holds the rule that picks the blocks.
"""

from __future__ import annotations

import math

import numpy as np

#: A further row block must cut the listed slots by at least this fraction.
MIN_BLOCK_GAIN = 0.1


def blocks_from_edges(edges, widths):
    """(k_max, narrow blocks) from the first sorted row of each block and the block widths.

    ``edges[b]`` counts the rows in blocks b, b + 1, ... (``edges[0]`` = N, non-increasing);
    blocks left without rows are dropped.
    """
    blocks = [(edges[b] - edges[b + 1], widths[b]) for b in range(len(edges) - 1)]
    blocks = [(rows, k) for rows, k in blocks if rows > 0]
    return int(widths[-1]), tuple(blocks)


def block_width(count, multiplier: float) -> int:
    """Width of a block whose rows have at most ``count`` neighbours: ceil(m count) + 4."""
    return math.ceil(int(count) * multiplier) + 4


def plan_blocks(counts, n_blocks: int, multiplier: float):
    """(k_max, narrow blocks) of at most ``n_blocks`` row blocks for neighbour ``counts``.

    The rule (module docstring): widths ``block_width(t)``, ceil(multiplier #{c > t}) + 4 rows
    above each boundary t, boundaries minimising the listed slots, and a further block only
    when it saves at least :data:`MIN_BLOCK_GAIN` of them. Exact dynamic programme over the
    distinct counts.
    """
    c = np.sort(np.asarray(counts, np.int64))
    n = c.size
    k_top = block_width(c[-1], multiplier)
    t = np.unique(c[c < c[-1]])
    if t.size > 512:  # boundaries at 512 spread counts are as good and keep the DP small
        t = np.unique(t[np.linspace(0, t.size - 1, 512).round().astype(np.int64)])
    width = np.ceil(t * multiplier).astype(np.int64) + 4
    t, width = t[width < k_top], width[width < k_top]
    above = n - np.searchsorted(c, t, side="right")  # #{c > t}
    rows_up = np.minimum(n, np.ceil(above * multiplier).astype(np.int64) + 4)
    best, plan = n * k_top, (k_top, ())
    # tail[i]: fewest slots above boundary i (rows above i pay their extra width), given the
    # boundaries chosen above it; nxt[m][i]: the next boundary up (-1: the top block)
    tail = rows_up * (k_top - width)
    nxt = [np.full(t.size, -1)]
    for m in range(1, n_blocks):
        total = n * width + tail
        if t.size and total.min() < (1.0 - MIN_BLOCK_GAIN) * best:
            i = int(np.argmin(total))
            best, chain = int(total[i]), [i]
            for level in range(m - 1, 0, -1):
                chain.append(int(nxt[level][chain[-1]]))
            edges = [n, *(int(rows_up[k]) for k in chain)]
            plan = blocks_from_edges(edges, [*(int(width[k]) for k in chain), k_top])
        if m == n_blocks - 1 or not t.size:
            break
        step = rows_up[:, None] * (width[None, :] - width[:, None]) + tail[None, :]
        step = np.where(np.arange(t.size)[None, :] > np.arange(t.size)[:, None], step, np.inf)
        nxt.append(np.argmin(step, axis=1))
        tail = np.min(step, axis=1)
    return plan
