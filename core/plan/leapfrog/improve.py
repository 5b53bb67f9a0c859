"""Local improvement of the planner's best block sequences (:func:`improve_block_runs`).

The beam search of :mod:`core.plan.leapfrog.cover` ranks block sequences by an estimate of their
moves (walls, doorways, blanks and the inventory are only estimated there), and the planner then
simulates the best few exactly. The exact plan of a sequence often gains from a small change the
estimate did not see: a block whose cameras the neighbouring blocks already photograph
(``_photograph_free``), two blocks laid in the other order, or a block replaced by another one
serving the same cameras nearer to its neighbours. :func:`improve_block_runs` tries every such
neighbour of the ``n_runs`` best block sequences exactly (first improvement, repeated while the
plan moves fewer tiles), and keeps a neighbour only when its simulated plan is better: it plans as
many cameras with as few weak photos (:mod:`core.plan.leapfrog.solvability`) in fewer moves (or,
as the best so far, less carrying) and passes ``keep`` (the planner's: its predicted world error is
no worse than that of the plan the search started from, and the tile laid last stays into the next
step as often: fewer tiles are never bought with accuracy or with Olsen & Hoover's leap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .blocks import Block
from .cover import BlockCosts

if TYPE_CHECKING:
    from collections.abc import Callable


def replacements(blocks: list[Block], seq: list[int], costs: BlockCosts, per_position: int) -> list[list[int]]:
    """Sequences with one block of ``seq`` replaced by another that serves every camera only it
    serves in ``seq``: per position the ``per_position`` cheapest by the estimated moves from the
    previous block and on to the next one (:class:`BlockCosts`)."""
    out = []
    served = [set(blocks[k].grids) for k in seq]
    for i in range(len(seq)):
        others = set().union(*(served[j] for j in range(len(seq)) if j != i))
        uniq = served[i] - others
        if not uniq:
            continue  # dropping the block is the neighbour to try
        alt = np.array([k for k, bk in enumerate(blocks) if k not in seq and uniq <= set(bk.grids)], np.int64)
        if not len(alt):
            continue
        est = costs.from_block(seq[i - 1], alt) if i > 0 else costs.n[alt].copy()
        if i + 1 < len(seq):
            est = est + np.array([costs.from_block(int(k), np.array([seq[i + 1]]))[0] for k in alt])
        for k in alt[np.argsort(est, kind="stable")[:per_position]]:
            out.append(seq[:i] + [int(k)] + seq[i + 1 :])
    return out


def neighbours(blocks: list[Block], seq: list[int], costs: BlockCosts, per_position: int) -> list[list[int]]:
    """Every sequence one change away from ``seq``: one block dropped, two neighbours swapped, one
    block replaced (:func:`replacements`)."""
    out = [seq[:i] + seq[i + 1 :] for i in range(len(seq))]
    out += [seq[:i] + [seq[i + 1], seq[i]] + seq[i + 2 :] for i in range(len(seq) - 1)]
    out += replacements(blocks, seq, costs, per_position)
    return [s for s in out if s]


def improve_block_runs(
    run_one: Callable,
    block_runs: list,
    best: tuple,
    tried_plans: list,
    n_runs: int = 3,
    per_position: int = 3,
    max_rounds: int = 6,
    keep: Callable[[Any], bool] | None = None,
) -> tuple:
    """Improve the ``n_runs`` best block sequences of ``block_runs`` by exact local search.

    Args:
        run_one: ``run_one(label, run, moves_cap) -> (key, plan, planner)``: plans one run exactly
            (keys compare as in :func:`plan_site`: failures, missed revisits, refused photos, moves,
            carrying, steps), or None once it moves more than ``moves_cap`` tiles (None: no cap).
        block_runs: (key, run index, run) of the block runs planned; each run carries
            ``sequence``, ``label``, ``blocks``, ``costs`` and ``with_sequence(seq)`` (a new run).
        best: (key, plan, planner) of the best plan so far.
        tried_plans: (key, index, plan, planner) of every plan made; the new ones are appended (the
            accuracy tie-break chooses among them).
        n_runs: block sequences improved, best first.
        per_position: replacement blocks tried per position of a sequence.
        max_rounds: improvements accepted per sequence.
        keep: ``keep(plan)``: whether a better neighbour's plan may be kept (None: any).

    Returns:
        The best (key, plan, planner), ``best`` when no neighbour is better.
    """
    seen: set = set()

    for key0, _oi, run0 in sorted(block_runs, key=lambda r: (r[0], r[1]))[:n_runs]:
        seq, cur = list(run0.sequence), key0
        seen.add(tuple(seq))
        for _round in range(max_rounds):
            better = None
            for nseq in neighbours(run0.blocks, seq, run0.costs, per_position):
                if tuple(nseq) in seen:
                    continue
                seen.add(tuple(nseq))
                # with every camera planned, no refused photo and no missed revisit in ``cur``, only
                # fewer moves than ``cur``'s or as few as ``best``'s can count (here and in the tie-break)
                cap = max(cur[3] - 1, best[0][3]) if tuple(cur[:3]) == (0, 0, 0) else None
                res = run_one(f"{run0.label}+local", run0.with_sequence(nseq), cap)
                if res is None:  # stopped once it moved more than ``cap`` tiles
                    continue
                key, plan, pl = res
                tried_plans.append((key, len(tried_plans), plan, pl))
                if key >= best[0] and key[:4] >= cur[:4]:
                    continue
                if keep is not None and not keep(plan):
                    continue
                if key < best[0]:
                    best = (key, plan, pl)
                if key[:4] < cur[:4]:  # fewer failures, weak photos or moves: take it and look around it
                    better = (key, nseq)
                    break
            if better is None:
                break
            cur, seq = better
    return best
