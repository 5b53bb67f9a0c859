"""A-posteriori covariance of the joint solve (Pedersini Eq. 10 / A.5), computed sparsely, and the
leave-one-out misclosure of every loop of adjoinments (:mod:`core.calib.network_solver`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ...errors import CalibrationError
from ...geometry.camera_model import CAMERA_PARAM_NAMES
from ...geometry.transforms import camera_centre_jacobian, so3_left_jacobian
from .consider import consider_sensitivities, held_columns, held_columns_none
from .data import LoopClosure, NetworkCovariance
from .gauge import _adjoin_cycles
from .lm import _colmap
from .model import _GROUP_SIZE, _PL_SIZE, _POSE_SIZE, _SX, _Model

_DENSE_LIMIT = 1500  # reduced systems up to this size are inverted densely


def _block_tridiagonal_selected_inverse(S: sp.spmatrix, dense_limit: int = _DENSE_LIMIT):
    """Selected inverse of a sparse SPD matrix: every entry of S^-1 inside S's band after a
    reverse Cuthill-McKee reordering (a block-tridiagonal recursion, O(n b^2)).

    Matrices up to ``dense_limit`` rows are inverted densely instead (every entry valid).

    Returns a function ``get(I, J) -> S^-1[I][:, J]`` valid for index pairs within the band.

    Raises:
        CalibrationError: (from ``get``) an entry outside the band was asked for.
    """
    return _block_tridiagonal_factor(S, dense_limit)[0]


def _block_tridiagonal_factor(S: sp.spmatrix, dense_limit: int = _DENSE_LIMIT):
    """:func:`_block_tridiagonal_selected_inverse`'s ``get``, from the same factorisation a
    ``solve(b) -> S^-1 b`` for (n, k) right-hand sides (block forward and back substitution
    through the recursion's Schur complements, O(n b k)), and ``pairs(I, J) -> S^-1[I_k, J_k]``
    (element by element, (k,) arrays, pairs within the band)."""
    n = S.shape[0]
    if n == 0:
        return (
            (lambda I, J: np.zeros((len(I), len(J)))),
            (lambda b: np.zeros_like(b)),
            (lambda I, J: np.zeros(len(I))),
        )
    if n <= dense_limit:
        Z = np.linalg.inv(S.toarray())
        Z = 0.5 * (Z + Z.T)
        return (
            (lambda I, J: Z[np.ix_(np.asarray(I, dtype=int), np.asarray(J, dtype=int))]),
            (lambda b: Z @ b),
            (lambda I, J: Z[np.asarray(I, dtype=int), np.asarray(J, dtype=int)]),
        )
    S = S.tocsr()
    perm = reverse_cuthill_mckee(S, symmetric_mode=True)
    inv_perm = np.empty(n, dtype=int)
    inv_perm[perm] = np.arange(n)
    Sp = S[perm][:, perm].tocoo()
    bw = int(np.max(np.abs(Sp.row - Sp.col))) if Sp.nnz else 0
    b = max(bw, 1)
    nb = -(-n // b)
    npad = nb * b
    Dg = np.zeros((nb, b, b))
    Of = np.zeros((max(nb - 1, 1), b, b))
    r, c, v = Sp.row, Sp.col, Sp.data
    br, bc = r // b, c // b
    m = br == bc
    np.add.at(Dg, (br[m], r[m] % b, c[m] % b), v[m])
    m = bc == br + 1
    np.add.at(Of, (br[m], r[m] % b, c[m] % b), v[m])
    for k in range(n, npad):  # padding: decoupled unit diagonal
        Dg[k // b, k % b, k % b] = 1.0
    Sinv = np.zeros((nb, b, b))
    for k in range(nb):
        Sk = Dg[k] if k == 0 else Dg[k] - Of[k - 1].T @ (Sinv[k - 1] @ Of[k - 1])
        Sinv[k] = np.linalg.inv(0.5 * (Sk + Sk.T))
    Zd = np.zeros((nb, b, b))
    Zo = np.zeros((max(nb - 1, 1), b, b))
    Zd[nb - 1] = Sinv[nb - 1]
    for k in range(nb - 2, -1, -1):
        X = Sinv[k] @ Of[k]
        Zo[k] = -X @ Zd[k + 1]
        Zd[k] = Sinv[k] + X @ Zd[k + 1] @ X.T
        Zd[k] = 0.5 * (Zd[k] + Zd[k].T)

    def get(I, J):
        II, JJ = np.meshgrid(np.asarray(I, dtype=int), np.asarray(J, dtype=int), indexing="ij")
        return pairs(II, JJ)

    def pairs(I, J):
        II = inv_perm[np.asarray(I, dtype=int)]
        JJ = inv_perm[np.asarray(J, dtype=int)]
        bi, bj = II // b, JJ // b
        oi, oj = II % b, JJ % b
        out = np.full(II.shape, np.nan)
        m0 = bi == bj
        out[m0] = Zd[bi[m0], oi[m0], oj[m0]]
        m1 = bj == bi + 1
        out[m1] = Zo[bi[m1], oi[m1], oj[m1]]
        m2 = bi == bj + 1
        out[m2] = Zo[bj[m2], oj[m2], oi[m2]]
        if np.any(np.isnan(out)):
            raise CalibrationError("internal: requested covariance entry outside the band")
        return out

    def solve(rhs):
        k = rhs.shape[1]
        c = np.zeros((npad, k))
        c[:n] = rhs[perm]
        c = c.reshape(nb, b, k)
        for i in range(1, nb):  # forward: c_i -= O_{i-1}^T S_{i-1}^-1 c_{i-1}
            c[i] -= Of[i - 1].T @ (Sinv[i - 1] @ c[i - 1])
        y = np.zeros_like(c)
        y[nb - 1] = Sinv[nb - 1] @ c[nb - 1]
        for i in range(nb - 2, -1, -1):  # back: y_i = S_i^-1 (c_i - O_i y_{i+1})
            y[i] = Sinv[i] @ (c[i] - Of[i] @ y[i + 1])
        return y.reshape(npad, k)[inv_perm]

    return get, solve, pairs


class _ConsiderBlocks:
    """Accumulates the consider covariance's blocks (:mod:`core.calib.network.consider`) that the
    result states, chunk by chunk of held columns: each camera block (its free parameters, in the
    order of ``blocks``) with its cross terms to its own held parameters, and each block of
    ``extra`` (rows of free indices, -1 padded: the placements' and boards' poses)."""

    def __init__(self, model: _Model, blocks: list, held, extra: np.ndarray, nfree: int):
        self.held = held
        self.blocks = blocks
        self.nfree = nfree
        self.any = False
        self.d_cam = [np.zeros((len(b), len(b))) for b in blocks]
        self.own = [np.flatnonzero(held.group == g) for g in range(model.G)]
        self.cross = [np.zeros((len(b), len(o))) for b, o in zip(blocks, self.own)]
        self.extra = np.where(extra >= 0, extra, nfree)
        self.d_extra = np.zeros((extra.shape[0], extra.shape[1], extra.shape[1]))

    def add(self, cols: np.ndarray, Y: np.ndarray) -> None:
        self.any = True
        var = self.held.var[cols]
        W = Y * np.sqrt(var)[None, :]
        for g, blk in enumerate(self.blocks):
            if len(blk) == 0:
                continue
            Wb = W[blk]
            self.d_cam[g] += Wb @ Wb.T
            own = self.own[g]  # its held columns (sorted); cols is a contiguous range
            if own.size:
                mine = (own >= cols[0]) & (own <= cols[-1])
                if mine.any():
                    local = own[mine] - cols[0]
                    self.cross[g][:, mine] -= Y[blk][:, local] * var[local][None, :]
        if self.extra.size:
            We = np.vstack([W, np.zeros((1, W.shape[1]))])[self.extra]  # (n_extra, width, chunk)
            self.d_extra += np.einsum("eik,ejk->eij", We, We)

    def pp_std_by_photo(self, model: _Model) -> np.ndarray:
        """(M,) the std per axis of each photo's held principal point that was considered, px (0: fitted or
        not considered)."""
        out = np.zeros(model.M)
        for g in range(model.G):
            own = self.own[g][self.held.intr_idx[self.own[g]] != _SX]
            if own.size:
                out[model.photo_group == g] = float(np.sqrt(self.held.var[own[0]]))
        return out

    def extra_block(self, e: int, keep: np.ndarray) -> np.ndarray:
        """The consider part of extra block ``e``'s covariance, its entries ``keep``."""
        return self.d_extra[e][np.ix_(keep, keep)]

    def camera_block(self, g: int, Ca: np.ndarray) -> tuple[np.ndarray, list]:
        """Group g's camera block with the consider part added and its held intrinsics appended
        (their variance and cross terms); returns (block, the held intrinsics' indices)."""
        own = self.own[g]
        if not self.any:
            return Ca, []
        n = Ca.shape[0]
        h = own.size
        out = np.zeros((n + h, n + h))
        out[:n, :n] = Ca + self.d_cam[g]
        if h:
            out[:n, n:] = self.cross[g]
            out[n:, :n] = self.cross[g].T
            out[n:, n:] = np.diag(self.held.var[own])
        return out, [int(k) for k in self.held.intr_idx[own]]


@dataclass(frozen=True)
class _Factor:
    """The solver's normal matrix at x, factored for selected inverses (:func:`_factor`): the camera
    blocks' inverses, the Schur complement S of the placements and boards and its banded selected
    inverse; everything :func:`_covariance` and :func:`_prior_hat_rows` read. Indices are free
    columns (``cm``: full index -> free column or -1)."""

    cm: np.ndarray
    J: sp.csc_matrix  # whitened Jacobian over the free columns (dots, then priors)
    nfree: int
    cam_f: np.ndarray  # free columns of the cameras (groups, poses)
    pl_f: np.ndarray  # free columns of the placements and boards
    blocks: list  # per group its free columns
    block_nodes: list  # per group its pose nodes
    pos_in_cam: np.ndarray  # free column -> position in cam_f (-1)
    pos_in_pl: np.ndarray  # free column -> position in pl_f (-1)
    Ainv_blocks: list  # per group the inverse of its block of N
    Ainv: sp.csc_matrix
    X: sp.csc_matrix  # A^-1 B
    Xr: sp.csr_matrix
    getZ: Callable  # S^-1 blocks
    solveS: Callable
    get_pairs: Callable


def _factor(model: _Model, x: np.ndarray, free: np.ndarray, dense_limit: int = _DENSE_LIMIT) -> _Factor:
    """Factor the whitened normal matrix N = J^T J at x (free columns ``free``) by the solver's
    Schur elimination: per camera group A_g^-1, X = A^-1 B, S = N_ll - B^T X and S's selected
    inverse (:func:`_block_tridiagonal_factor` with ``dense_limit``).

    Raises:
        CalibrationError: a camera's parameters are not determined by its dots.
    """
    cm = _colmap(free)
    J = model.jacobian(x, cm).tocsc()
    N = (J.T @ J).tocsc()
    nfree = N.shape[0]
    # which free params are camera-side (groups + poses) vs placement-side
    full_idx = np.flatnonzero(free)
    is_cam = full_idx < model.off_l
    cam_f = np.flatnonzero(is_cam)
    pl_f = np.flatnonzero(~is_cam)
    # camera blocks: per group, its params and its pose nodes' poses (a pose node belongs to one
    # group); boards go with the placements into the reduced system (they tie groups together)
    blocks = []
    block_nodes = []
    for g in range(model.G):
        cols = [cm[g * _GROUP_SIZE + k] for k in range(_GROUP_SIZE) if cm[g * _GROUP_SIZE + k] >= 0]
        nodes = []
        for p in np.flatnonzero(model.pose_group == g):
            pj = model.off_p + _POSE_SIZE * p
            if cm[pj] >= 0:
                cols += [cm[pj + k] for k in range(_POSE_SIZE)]
                nodes.append(int(p))
        blocks.append(np.array(cols, dtype=int))
        block_nodes.append(nodes)
    Ncc = N[cam_f][:, cam_f].tocoo()
    Ncl = N[cam_f][:, pl_f].tocsc()
    Nll = N[pl_f][:, pl_f].tocsc()
    pos_in_cam = np.full(nfree, -1, dtype=int)
    pos_in_cam[cam_f] = np.arange(cam_f.size)
    # N_cc is block diagonal by group (a dot or a lens prior touches one group's intrinsics and
    # poses): every block at once, padded with the identity to the largest, inverted in one call
    locs = [pos_in_cam[blk] for blk in blocks]
    sizes = np.array([loc.size for loc in locs], dtype=int)
    bmax = int(sizes.max()) if sizes.size else 0
    grp = np.full(cam_f.size, -1, dtype=int)
    slot = np.full(cam_f.size, -1, dtype=int)
    for g, loc in enumerate(locs):
        grp[loc] = g
        slot[loc] = np.arange(loc.size)
    if np.any(grp[Ncc.row] != grp[Ncc.col]):
        raise CalibrationError("internal: the cameras' normal matrix couples two camera groups")
    Ab = np.zeros((len(blocks), bmax, bmax))
    pad = np.arange(bmax)[None, :] >= sizes[:, None]
    Ab[:, np.arange(bmax), np.arange(bmax)] = pad.astype(float)
    np.add.at(Ab, (grp[Ncc.row], slot[Ncc.row], slot[Ncc.col]), Ncc.data)
    try:
        Abinv = np.linalg.inv(Ab) if bmax else Ab
    except np.linalg.LinAlgError:
        raise CalibrationError("a camera's parameters are not determined by its dots (too few or degenerate)") from None
    Ainv_blocks = [Abinv[g, : sizes[g], : sizes[g]] for g in range(len(blocks))]
    rr = [np.repeat(loc, loc.size) for loc in locs]
    cc = [np.tile(loc, loc.size) for loc in locs]
    vv = [Ainv_blocks[g].ravel() for g in range(len(blocks))]
    Ainv = (
        sp.csc_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=(cam_f.size, cam_f.size))
        if len(blocks) and sizes.sum()
        else sp.csc_matrix((cam_f.size, cam_f.size))
    )
    X = (Ainv @ Ncl).tocsc()  # A^-1 B
    S = (Nll - Ncl.T @ X).tocsc()
    S = 0.5 * (S + S.T)
    getZ, solveS, get_pairs = _block_tridiagonal_factor(S, dense_limit)
    pos_in_pl = np.full(nfree, -1, dtype=int)
    pos_in_pl[pl_f] = np.arange(pl_f.size)
    return _Factor(
        cm=cm,
        J=J,
        nfree=nfree,
        cam_f=cam_f,
        pl_f=pl_f,
        blocks=blocks,
        block_nodes=block_nodes,
        pos_in_cam=pos_in_cam,
        pos_in_pl=pos_in_pl,
        Ainv_blocks=Ainv_blocks,
        Ainv=Ainv,
        X=X,
        Xr=X.tocsr(),
        getZ=getZ,
        solveS=solveS,
        get_pairs=get_pairs,
    )


def _prior_hat_rows(model: _Model, fac: _Factor) -> np.ndarray:
    """The priors' share of the hat matrix's trace, ``tr(N^-1 J_p^T J_p)`` (Pedersini's normal
    matrix N with the priors' rows J_p, whitened), row by row (n_prior,), from the selected inverse
    of :func:`_factor` (:func:`_prior_hat_trace` is their sum).

    Each prior row u (its whitened Jacobian row over the free columns: camera part u_c, placement
    and board part u_l) adds ``u^T N^-1 u = u_c^T A^-1 u_c + y^T Z y`` with ``y = X^T u_c - u_l``
    (N^-1 by blocks: ``[[A^-1 + X Z X^T, -X Z], [-Z X^T, Z]]``, Z = S^-1): 1 when the prior alone
    fixes what it constrains, 0 when the dots do. The free parameters minus this sum is the trace of
    the dots' hat matrix ``tr(N^-1 J_d^T J_d)``, the parameters the dots pay for
    (:func:`core.calib.uncertainty.effective_sigma`). y's entries lie on placements a prior couples
    or that one camera sees together, so all their pairs are inside the selected inverse's band.
    """
    Jp = fac.J[2 * model.K :].tocsr()
    out = np.zeros(Jp.shape[0])
    if Jp.nnz == 0:
        return out
    Uc = Jp[:, fac.cam_f]
    Ul = Jp[:, fac.pl_f]
    if fac.cam_f.size:
        out += np.asarray((Uc @ fac.Ainv).multiply(Uc).sum(axis=1)).ravel()
    Y = (Uc @ fac.X - Ul).tocsr() if fac.cam_f.size else Ul.tocsr()
    Y.eliminate_zeros()
    counts = np.diff(Y.indptr)
    for k in np.unique(counts[counts > 0]):  # rows with k entries together
        rows = np.flatnonzero(counts == k)
        at = Y.indptr[rows][:, None] + np.arange(k)[None, :]
        c, v = Y.indices[at], Y.data[at]
        ia = np.repeat(c, k, axis=1).ravel()
        ib = np.tile(c, (1, k)).ravel()
        w = (np.repeat(v, k, axis=1) * np.tile(v, (1, k))).ravel()
        out[rows] += (w * fac.get_pairs(ia, ib)).reshape(len(rows), k * k).sum(axis=1)
    return out


def _prior_pull(model: _Model, x: np.ndarray, fac: _Factor) -> float:
    """``g^T N^-1 g`` with ``g = J_p^T r_p`` the priors' (whitened) gradient at x, by block
    elimination through :func:`_factor` (``u_l = S^-1 (g_l - X^T g_c)``, ``u_c = A^-1 g_c - X u_l``).

    At the optimum the dots pull against the priors with the same gradient, and weighting the dots
    by a factor a (sigma_k^2 / sigma^2) moves their squared residuals by ``d RSS / d a = -2 sigma_k^2
    g^T N^-1 g`` (the envelope of ``a |r_d|^2 + |r_p|^2``): the noise loop extrapolates the
    residuals to another sigma with it (``noise._sigma_fixed_point``).
    """
    r_p = model.residuals(x)[2 * model.K :]
    if r_p.size == 0:
        return 0.0
    g = np.asarray(fac.J[2 * model.K :].T @ r_p).ravel()
    g_c, g_l = g[fac.cam_f], g[fac.pl_f]
    u_l = fac.solveS((g_l - fac.X.T @ g_c)[:, None])[:, 0] if fac.pl_f.size else np.zeros(0)
    u_c = fac.Ainv @ g_c - (fac.X @ u_l if fac.pl_f.size else 0.0) if fac.cam_f.size else np.zeros(0)
    return float(g_c @ u_c + g_l @ u_l)


def _prior_hat_trace(model: _Model, fac: _Factor) -> float:
    """``tr(N^-1 J_p^T J_p)``, the priors' share of the hat matrix (:func:`_prior_hat_rows`)."""
    return float(np.sum(_prior_hat_rows(model, fac)))


def _covariance(
    model: _Model,
    x: np.ndarray,
    free: np.ndarray,
    dense_limit: int = _DENSE_LIMIT,
    factor: _Factor | None = None,
    prior_trace: float | None = None,
):
    """Sparse a-posteriori covariance (Pedersini Eq. A.5) from the whitened Jacobian at x.

    The reduced placement system goes through :func:`_block_tridiagonal_selected_inverse` with
    ``dense_limit`` (0 forces the banded recursion at any size). ``factor``: a :func:`_factor` of
    the same model, x and weights (the noise loop's last one), reused instead of factoring again,
    with its ``prior_trace`` when known.

    Returns (NetworkCovariance, getZ, prior_trace) where getZ(i_placement, j_placement) returns the
    6x6 (full placement parameter) cross-covariance, zeros where fixed, and prior_trace is
    :func:`_prior_hat_trace`.
    """
    fac = factor if factor is not None else _factor(model, x, free, dense_limit)
    if prior_trace is None or factor is None:
        prior_trace = _prior_hat_trace(model, fac)
    cm, J, nfree = fac.cm, fac.J, fac.nfree
    cam_f, pl_f, blocks, block_nodes = fac.cam_f, fac.pl_f, fac.blocks, fac.block_nodes
    pos_in_cam, pos_in_pl = fac.pos_in_cam, fac.pos_in_pl
    Ainv_blocks, Ainv, X, getZ, solveS = fac.Ainv_blocks, fac.Ainv, fac.X, fac.getZ, fac.solveS
    held = held_columns(model, free) if model.options.consider_held else held_columns_none()
    P, B = model.P, model.B
    extra = np.full((P + B, _POSE_SIZE), -1, dtype=int)  # placements (x, y, yaw), then boards
    for i in range(P):
        extra[i, :3] = cm[model.off_l + _PL_SIZE * i + np.arange(3)]
    for b in range(B):
        extra[P + b] = cm[model.off_b + _POSE_SIZE * b + np.arange(_POSE_SIZE)]
    consider = _ConsiderBlocks(model, blocks, held, extra, nfree)
    if held.full_idx.size:
        for cols, Y in consider_sensitivities(model, x, J, cm, held, cam_f, pl_f, Ainv, X, solveS):
            consider.add(cols, Y)

    M, P = model.M, model.P
    n_cam = len(CAMERA_PARAM_NAMES) + 1  # the kernel's parameters, then sx (held or fitted)
    pose_cov = np.zeros((M, _POSE_SIZE, _POSE_SIZE))
    intr_cov = np.zeros((M, _GROUP_SIZE, _GROUP_SIZE))
    cam_cov = np.zeros((M, n_cam, n_cam))
    cen_cov = np.zeros((M, 3, 3))
    cen_held = np.zeros((M, 3, 3))  # the held parameters' share of cen_cov
    _, pose, _ = model._unpack(x)
    R = model.rotations(x)
    Xr = fac.Xr
    for g, blk in enumerate(blocks):
        loc = pos_in_cam[blk]
        if loc.size == 0:
            continue
        Xa = Xr[loc]
        cols = np.unique(Xa.indices)
        Ca = Ainv_blocks[g].copy()
        if cols.size:
            Xd = Xa[:, cols].toarray()
            Z = getZ(cols, cols)
            Ca += Xd @ Z @ Xd.T
        # the held parameters' share (consider covariance), then the held ones themselves
        Ca, held_intr = consider.camera_block(g, Ca)
        # unpack into intrinsics / poses: Ca is [free intrinsics gi | poses | held intrinsics]
        gi = [k for k in range(_GROUP_SIZE) if cm[g * _GROUP_SIZE + k] >= 0]
        ng = len(gi)
        n_pose = _POSE_SIZE * len(block_nodes[g])
        intr_at = list(range(ng)) + [ng + n_pose + t for t in range(len(held_intr))]
        gi_all = gi + held_intr
        ci = np.zeros((_GROUP_SIZE, _GROUP_SIZE))
        ci[np.ix_(gi_all, gi_all)] = Ca[np.ix_(intr_at, intr_at)]
        slot = {p: k for k, p in enumerate(block_nodes[g])}
        for j in np.flatnonzero(model.photo_group == g):
            p = int(model.photo_pose[j])
            if p not in slot:
                continue
            s0 = ng + _POSE_SIZE * slot[p]
            pose_cov[j] = Ca[s0 : s0 + _POSE_SIZE, s0 : s0 + _POSE_SIZE]
            intr_cov[j] = ci
            # full camera block [w, t | intrinsics] with cross terms, w -> left perturbation
            # (the kernel's parameters, then sx: CAMERA_PARAM_NAMES + ("sx",))
            sel = np.r_[s0 : s0 + _POSE_SIZE, intr_at].astype(int)
            full = np.zeros((n_cam, n_cam))
            where = np.r_[0:_POSE_SIZE, [_POSE_SIZE + k for k in gi_all]].astype(int)
            full[np.ix_(where, where)] = Ca[np.ix_(sel, sel)]
            T = np.eye(n_cam)
            T[:3, :3] = so3_left_jacobian(pose[p, :3])
            cam_cov[j] = T @ full @ T.T
            A3 = camera_centre_jacobian(R[p], pose[p, 3:])  # in the left perturbation
            cen_cov[j] = A3 @ cam_cov[j][:_POSE_SIZE, :_POSE_SIZE] @ A3.T
            if consider.any:
                T6 = T[:_POSE_SIZE, :_POSE_SIZE]
                d_pose = consider.d_cam[g][s0 : s0 + _POSE_SIZE, s0 : s0 + _POSE_SIZE]
                cen_held[j] = A3 @ T6 @ d_pose @ T6.T @ A3.T
    pl_cov = np.zeros((P, 3, 3))

    def pl_full_idx(i):
        return np.array([cm[model.off_l + _PL_SIZE * i + k] for k in range(_PL_SIZE)])

    for i in range(P):
        fi = pl_full_idx(i)[:3]
        ok = fi >= 0
        if ok.any():
            loc = pos_in_pl[fi[ok]]
            Z = getZ(loc, loc) + consider.extra_block(i, np.flatnonzero(ok))
            blk = np.zeros((3, 3))
            blk[np.ix_(ok, ok)] = Z
            pl_cov[i] = blk

    B = model.B
    board_cov = np.zeros((B, _POSE_SIZE, _POSE_SIZE))
    wb = model.board_x(x)[:, :3]
    for b in range(B):
        fi = np.array([cm[model.off_b + _POSE_SIZE * b + k] for k in range(_POSE_SIZE)])
        if np.all(fi >= 0):
            T = np.eye(_POSE_SIZE)
            T[:3, :3] = so3_left_jacobian(wb[b])  # w -> a small rotation about the world axes
            Zb = getZ(pos_in_pl[fi], pos_in_pl[fi]) + consider.extra_block(P + b, np.arange(_POSE_SIZE))
            board_cov[b] = T @ Zb @ T.T

    def cross(i, j):
        fi, fj = pl_full_idx(i), pl_full_idx(j)
        oi, oj = fi >= 0, fj >= 0
        out = np.zeros((_PL_SIZE, _PL_SIZE))
        if oi.any() and oj.any():
            out[np.ix_(oi, oj)] = getZ(pos_in_pl[fi[oi]], pos_in_pl[fj[oj]])
        return out

    cov = NetworkCovariance(
        photo_names=model.obs.photo_names,
        placement_ids=tuple(p.id for p in model.placements),
        sigma_px=model.sigma,
        camera_centre_cov_m2=cen_cov,
        camera_centre_std_m=np.sqrt(np.maximum(np.diagonal(cen_cov, axis1=1, axis2=2), 0.0)),
        pose_cov=pose_cov,
        intrinsics_cov=intr_cov,
        f_std_mm=np.sqrt(np.maximum(intr_cov[:, 0, 0], 0.0)),
        kappa1_std_per_mm2=np.sqrt(np.maximum(intr_cov[:, 1, 1], 0.0)),
        placement_cov=pl_cov,
        placement_std_m=np.sqrt(np.maximum(np.diagonal(pl_cov, axis1=1, axis2=2)[:, :2], 0.0)),
        placement_std_yaw_deg=np.degrees(np.sqrt(np.maximum(pl_cov[:, 2, 2], 0.0))),
        camera_cov=cam_cov,
        board_ids=model.rig.board_ids,
        board_cov=board_cov,
        camera_centre_cov_held_m2=cen_held,
        held_principal_point_std_px=consider.pp_std_by_photo(model),
    )
    return cov, cross, prior_trace


def _loop_closures(model: _Model, x: np.ndarray, cross) -> tuple[LoopClosure, ...]:
    cyc = _adjoin_cycles(model.placements)
    if not cyc:
        return ()
    r_pr = model._prior_res(x)
    cm = np.arange(model.n_full)
    J = model.jacobian(x, cm).tocsr()[2 * model.K :]
    out = []
    for e, i, j, length in cyc:
        r = r_pr[3 * e : 3 * e + 3]
        Je = J[3 * e : 3 * e + 3].toarray()
        ci = model.off_l + _PL_SIZE * i + np.arange(_PL_SIZE)
        cj = model.off_l + _PL_SIZE * j + np.arange(_PL_SIZE)
        Jij = np.hstack([Je[:, ci], Je[:, cj]])
        C = np.block([[cross(i, i), cross(i, j)], [cross(j, i), cross(j, j)]])
        H = Jij @ C @ Jij.T
        try:
            Minv = np.linalg.inv(np.eye(3) - H)
        except np.linalg.LinAlgError:
            continue
        loo = Minv @ r
        sd = np.sqrt(np.maximum(np.diag(Minv), 0.0))
        s_xy, s_yaw = model.e_sxy[e], model.e_syaw[e]
        gap = loo[:2] * s_xy * 1000.0
        out.append(
            LoopClosure(
                placement=model.placements[i].id,
                adjoins=model.placements[j].id,
                n_adjoinments=int(length),
                gap_mm=(float(gap[0]), float(gap[1])),
                gap_yaw_deg=float(np.degrees(loo[2] * s_yaw)),
                gap_std_mm=(float(sd[0] * s_xy * 1000), float(sd[1] * s_xy * 1000)),
                per_adjoinment_mm=float(np.hypot(*gap) / length),
            )
        )
    return tuple(out)
