"""The gauge of the joint solve (which placements are held at nominal) and the graph of adjoinments
(:mod:`core.calib.network_solver`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.cluster.hierarchy import DisjointSet
from scipy.sparse.csgraph import connected_components

from ...errors import InputError
from ...target import Placement
from ..observations import Observations
from .data import NetworkProblem


def _gauge_anchors(problem: NetworkProblem, obs: Observations, placements: Sequence[Placement]):
    """Anchor placements (held at nominal) and warnings (see the module docstring)."""
    P, M = len(placements), len(problem.photos)
    idx = {p.id: i for i, p in enumerate(placements)}
    anchors = []
    if problem.anchor_id is not None:
        if problem.anchor_id not in idx:
            raise InputError(f"anchor {problem.anchor_id!r} is not a placement id", field="anchor_id")
        anchors.append(idx[problem.anchor_id])
    surveyed = [i for i, p in enumerate(placements) if p.surveyed]
    if not anchors and not surveyed and P:
        anchors.append(0)
    warnings: list[str] = []
    if P == 0:
        return anchors, warnings
    # graph: nodes 0..P-1 placements, P..P+M-1 photos
    rows, cols = [], []
    for i, p in enumerate(placements):
        for a in p.adjoins:
            if a in idx:
                rows.append(i), cols.append(idx[a])
    has = obs.placement_idx >= 0
    rows += list(obs.placement_idx[has])
    cols += list(P + obs.photo_idx[has])
    # photos of one fixed camera share its pose: a fixed camera ties the groups of its photos together
    first_of: dict[str, int] = {}
    for j, ph in enumerate(problem.photos):
        if getattr(ph, "fixed_pose", False):
            cid = ph.camera_id or ph.name
            if cid in first_of:
                rows.append(P + first_of[cid]), cols.append(P + j)
            else:
                first_of[cid] = j
    n = P + M
    Gm = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    ncomp, lab = connected_components(Gm, directed=False)
    grounded = np.zeros(ncomp, dtype=bool)
    for i in anchors + surveyed:
        grounded[lab[i]] = True
    fixed_photos = np.unique(obs.photo_idx[~has])
    for j in fixed_photos:
        grounded[lab[P + j]] = True
    for cidx in range(ncomp):
        if grounded[cidx]:
            continue
        members = np.flatnonzero(lab[:P] == cidx)
        if members.size == 0:
            continue
        a = int(members[0])
        anchors.append(a)
        ph = [problem.photos[j - P].name for j in np.flatnonzero(lab == cidx) if j >= P]
        warnings.append(
            f"placements {', '.join(placements[m].id for m in members[:6])}"
            f"{' ...' if members.size > 6 else ''} are tied to no anchor, survey or prior chain: "
            f"{placements[a].id} is held at its nominal pose"
            + (f" and the world poses of {', '.join(ph[:6])} rest on it" if ph else "")
            + "; add an adjoins link or survey one of them"
        )
    return anchors, warnings


def _adjoin_cycles(placements: Sequence[Placement]):
    """Closing edges of the adjoins graph and their loop lengths.

    Edges are taken in laying order (placements in input order, each one's ``adjoins`` in
    order); an edge joining two placements already connected closes a loop (Kruskal with a
    union-find), so the closing edge of a leapfrog loop is the last tile's link to the first.
    """
    idx = {p.id: i for i, p in enumerate(placements)}
    n = len(placements)
    sets = DisjointSet(range(n))
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    out = []
    k = 0
    for i, p in enumerate(placements):
        for a in p.adjoins:
            if a not in idx:
                continue
            j = idx[a]
            if sets.merge(i, j):
                adj[i].append(j), adj[j].append(i)
            else:
                # loop length: tree path i -> j (BFS) + this edge
                prev: dict[int, Any] = {i: None}
                queue = [i]
                while queue and j not in prev:
                    u = queue.pop(0)
                    for v in adj[u]:
                        if v not in prev:
                            prev[v] = u
                            queue.append(v)
                length, v = 1, j
                while prev.get(v) is not None:
                    v = prev[v]
                    length += 1
                out.append((k, i, j, length))
            k += 1
    return out
