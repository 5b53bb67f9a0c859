"""Faults the joint solve finds instead of absorbing: outlier dots, wrong photos, knocked tiles
(:mod:`core.calib.network_solver`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ...target import Placement
from ..observations import Observations
from .data import Fault, NetworkOptions
from .model import _Model


def _detect_faults(model: _Model, x: np.ndarray, sigma_px: float, options: NetworkOptions, placements, knock_test=None):
    """Outlier dots, wrong photos, knocked placements. Returns (faults, drop_mask, splits)."""
    obs = model.obs
    pred = model.predict_px(x)
    e = np.linalg.norm(pred - model.uv, axis=1)
    e = np.where(np.isfinite(e), e, np.inf)
    thr = max(options.outlier_k * sigma_px, options.outlier_floor_px)
    # each dot is judged against its own std (a doubtful dot within k of its stated std is kept)
    thr_k = np.maximum(options.outlier_k * sigma_px * model.dot_scale, options.outlier_floor_px)
    out = e > thr_k
    faults: list[Fault] = []
    drop = np.zeros(obs.n, dtype=bool)
    ids = [p.id for p in placements]
    # photos
    bad_photos = set()
    for j in np.unique(model.oj[out]):
        mine = model.oj == j
        frac = out[mine].mean()
        if mine.sum() >= 4 and frac >= options.photo_outlier_fraction:
            bad_photos.add(int(j))
            s = obs.photo_steps[j]
            med = float(np.median(e[mine]))
            faults.append(
                Fault(
                    "photo",
                    f"photo {obs.photo_names[j]!r}"
                    + (f" (step {s})" if s is not None else "")
                    + f": {int(out[mine].sum())} of {int(mine.sum())} dots disagree with "
                    + (f"the placements of step {s}" if s is not None else "their world points")
                    + f" (median {med:.2f} px, threshold {thr:.2f} px): was it taken in another "
                    "step, or is it another camera's photo? Excluded.",
                    photo=obs.photo_names[j],
                    residual_px=med,
                )
            )
            drop |= mine
    # placements seen in several steps with suspicious dots: a likelihood-ratio test of "one
    # pose" against "moved before step s" (knock_test re-solves the network with the split)
    splits = []
    steps_arr = np.array([obs.photo_steps[j] if obs.photo_steps[j] is not None else -1 for j in model.oj])
    usable = ~drop
    explained = np.zeros(obs.n, dtype=bool)
    suspicious = usable & (e > options.knock_screen_k * sigma_px * model.dot_scale)
    for i in np.unique(model.oi[suspicious]):
        if i < 0:
            continue
        mine_k = np.flatnonzero(usable & (model.oi == i))
        st = np.unique(steps_arr[mine_k])
        if st.size < 2 or knock_test is None:
            continue
        best, s_best = knock_test(int(i), [int(v) for v in st[1:]], usable)
        if s_best is None or best < options.knock_chi2:
            continue
        before = [int(v) for v in st[st < s_best]]
        after = [int(v) for v in st[st >= s_best]]
        ph_b = sorted({obs.photo_names[j] for j in np.unique(model.oj[mine_k[steps_arr[mine_k] < s_best]])})
        ph_a = sorted({obs.photo_names[j] for j in np.unique(model.oj[mine_k[steps_arr[mine_k] >= s_best]])})
        emax = float(np.max(e[mine_k]))
        new_id = f"{ids[i]}@{s_best}"
        faults.append(
            Fault(
                "placement",
                f"placement {ids[i]!r}: its dots in photo(s) {', '.join(ph_a)} "
                f"(step(s) {', '.join(map(str, after))}) disagree with photo(s) {', '.join(ph_b)} "
                f"(step(s) {', '.join(map(str, before))}) (chi^2 drops by {best:.0f} when it may move, "
                f"dots up to {emax:.2f} px off): the tile moved before step {s_best} (knocked?). "
                f"Split: {new_id!r} (steps {', '.join(map(str, after))}) is solved free, with no prior.",
                placement=ids[i],
                residual_px=emax,
            )
        )
        splits.append((int(i), s_best))
        explained[mine_k] = True
    rest = out & ~drop & ~explained
    # single dots
    for k in np.flatnonzero(rest):
        j = model.oj[k]
        i = model.oi[k]
        pl = f" on placement {ids[i]!r}" if i >= 0 else ""
        faults.append(
            Fault(
                "dot",
                f"photo {obs.photo_names[j]!r}: dot {obs.dot_label(k)}{pl} is off by "
                f"{e[k]:.2f} px ({e[k] / (sigma_px * model.dot_scale[k]):.1f} sigma"
                + (f" of its own std {sigma_px * model.dot_scale[k]:.2f} px" if model.dot_scale[k] > 1.0 else "")
                + "): excluded (occluded, mis-detected or a stray blob?)",
                photo=obs.photo_names[j],
                rc=(int(obs.rc[k][0]), int(obs.rc[k][1])),
                placement=ids[i] if i >= 0 else None,
                residual_px=float(e[k]),
            )
        )
        drop[k] = True
    return faults, drop, splits


def _apply_splits(obs: Observations, placements: list[Placement], splits, x_pl: dict):
    """Split placements at a step: later-step dots go to a new free placement."""
    placements = list(placements)
    pl_idx = obs.placement_idx.copy()
    steps_arr = np.array([obs.photo_steps[j] if obs.photo_steps[j] is not None else -1 for j in obs.photo_idx])
    for i, s in splits:
        p = placements[i]
        new = Placement(
            id=f"{p.id}@{s}",
            kind=p.kind,
            corner_m=p.corner_m,
            yaw_deg=p.yaw_deg,
            steps=tuple(t for t in p.steps if t >= s),
            adjoins=(),
            surveyed=False,
        )
        placements[i] = Placement(
            id=p.id,
            kind=p.kind,
            corner_m=p.corner_m,
            yaw_deg=p.yaw_deg,
            steps=tuple(t for t in p.steps if t < s),
            adjoins=p.adjoins,
            surveyed=p.surveyed,
            sigma_m=p.sigma_m,
            sigma_yaw_deg=p.sigma_yaw_deg,
        )
        placements.append(new)
        x_pl[len(placements) - 1] = x_pl.get(i)
        pl_idx[(obs.placement_idx == i) & (steps_arr >= s)] = len(placements) - 1
    obs2 = dataclasses.replace(obs, placement_idx=pl_idx, placement_ids=tuple(p.id for p in placements))
    return obs2, placements


def _remap_split(obs_all: Observations, obs: Observations, keep_idx: np.ndarray) -> np.ndarray:
    """Placement indices of all observations after a split (kept ones follow the split model)."""
    pl = obs_all.placement_idx.copy()
    pl[keep_idx] = obs.placement_idx
    return pl
