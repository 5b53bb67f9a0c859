"""What the joint solve optimises: parameter layout, residuals, priors and the analytic sparse Jacobian.

The model and its parameters are described in :mod:`core.calib.network_solver`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from ...geometry.camera_model import INTRINSIC_NAMES, POSE_PARAM_NAMES, TsaiCamera, d_uv_d_sx, project_points
from ...geometry.transforms import rotvec_to_matrix, so3_left_jacobian
from ...target import Placement, yaw_matrix
from ..observations import Observations
from .data import NetworkOptions, NetworkProblem
from .rig import check_rig_consistency, initial_rig_poses, rig_layout

#: Each camera's intrinsics block: the kernel's (f_mm, kappa1_per_mm2, cx_px, cy_px,
#: kappa2_per_mm4), then Tsai's horizontal scale factor ``sx`` (fitted with ``fit_sx``, else held
#: at the initial camera's: the kernel takes it as a constant, its column is ``(u - cx) / sx``).
GROUP_PARAM_NAMES = INTRINSIC_NAMES + ("sx",)
_GROUP_SIZE = len(GROUP_PARAM_NAMES)
_N_KERNEL = len(INTRINSIC_NAMES)
_SX = GROUP_PARAM_NAMES.index("sx")
_POSE_SIZE = len(POSE_PARAM_NAMES)  # w (3, rad), t (3, m)
_PL_SIZE = 6  # dx_m, dy_m, dyaw_rad, dz_m, slope_x, slope_y


# ============================================================================ the model
class _Model:
    """Parameter layout, residuals and analytic sparse Jacobian of one network problem.

    Full parameter vector: [groups (G x 6: the kernel's intrinsics, f, kappa1, cx, cy, kappa2, then sx)]
    [pose nodes (NP x 6: w, t)] [placements (P x 6: dx, dy, dyaw, dz, slope_x, slope_y)]
    [boards (B x 6: w, t)]; ``free`` selects the estimated ones. The block sizes are
    ``_GROUP_SIZE`` (:data:`GROUP_PARAM_NAMES`), ``_POSE_SIZE`` and ``_PL_SIZE``;
    ``photo_group`` maps each photo to its intrinsics block (photos sharing a ``camera_id`` share
    one), ``photo_pose`` to its pose node (photos of a ``fixed_pose`` camera share one,
    :mod:`core.calib.network.rig`), ``obs.board_idx`` each dot to its board, and every column
    index is ``offset + block * size + k``. A pose is ``R = exp([w]x) R0`` (w about the camera's
    own axes), a board ``R_world_board = exp([w]x) R0b`` (w about the world axes) with
    ``t_world_board_m`` as the translation.
    """

    def __init__(
        self,
        problem: NetworkProblem,
        obs: Observations,
        placements: Sequence[Placement],
        options: NetworkOptions,
        sigma_px: float,
        anchors: Sequence[int],
    ):
        self.problem = problem
        self.obs = obs
        self.placements = tuple(placements)
        self.options = options
        self.sigma = float(sigma_px)
        #: per-observation noise scale (1 = the global sigma); set by the per-photo noise stage
        self.noise_scale = np.ones(len(obs.photo_idx))
        #: per-observation fixed std relative to its photo's noise (>= 1: a doubtful dot's own std)
        self.dot_scale = np.asarray(obs.dot_scale, dtype=float)
        photos = problem.photos
        M, P = len(photos), len(self.placements)
        self.M, self.P = M, P
        # physical cameras
        cam_ids = [ph.camera_id or ph.name for ph in photos]
        self.group_names = list(dict.fromkeys(cam_ids))
        self.G = len(self.group_names)
        self.photo_group = np.array([self.group_names.index(c) for c in cam_ids], dtype=int)
        # shared poses and boards: the initial values from every photo (the same for every rebuilt
        # model, so parameters transfer), the gauge from the photos that have dots
        check_rig_consistency(photos)
        seen = np.bincount(obs.photo_idx, minlength=M) > 0 if obs.n else np.zeros(M, dtype=bool)
        self.rig = rig_layout(photos, seen)
        self.NP, self.B = self.rig.n_poses, self.rig.n_boards
        self.photo_pose = self.rig.photo_pose
        self.pose_group = np.array([self.group_names.index(g) for g in self.rig.pose_group], dtype=int)
        given = {b.id: (b.R_world_board, b.t_world_board_m) for b in problem.initial_board_poses}
        self.R0, self.t0, self.R0b, self.t0b = initial_rig_poses(rig_layout(photos), photos, given)
        self.fit_k2 = np.zeros(self.G, dtype=bool)
        self.fit_sx = np.zeros(self.G, dtype=bool)
        for j, ph in enumerate(photos):
            self.fit_k2[self.photo_group[j]] |= getattr(ph, "lens_model", "kappa1") == "kappa1_kappa2"
            self.fit_sx[self.photo_group[j]] |= bool(getattr(ph, "fit_sx", False))
        self.pix = np.array([ph.initial_camera.pixel_size_mm for ph in photos]).reshape(M, 2)
        self.fit_pp = np.zeros(self.G, dtype=bool)
        self.f_nom = np.full(self.G, np.nan)
        for j, ph in enumerate(photos):
            g = self.photo_group[j]
            self.fit_pp[g] |= bool(ph.fit_principal_point)
            if ph.focal_length_mm is not None and np.isnan(self.f_nom[g]):
                self.f_nom[g] = float(ph.focal_length_mm)
        self.pp0 = np.zeros((self.G, 2))
        for g in range(self.G):
            self.pp0[g] = np.mean(
                [photos[j].initial_camera.principal_point_px for j in np.flatnonzero(self.photo_group == g)], axis=0
            )
        # the prior is about the nominal principal point, not a per-view estimate of it (a single
        # planar view determines it poorly: centring the prior there would make it no prior)
        self.pp_prior = self.pp0.copy()
        for g in range(self.G):
            nominal = [
                photos[j].principal_point_prior_px
                for j in np.flatnonzero(self.photo_group == g)
                if photos[j].principal_point_prior_px is not None
            ]
            if nominal:
                self.pp_prior[g] = np.mean(np.asarray(nominal, dtype=float), axis=0)
        self.n_full = self.G * _GROUP_SIZE + self.NP * _POSE_SIZE + P * _PL_SIZE + self.B * _POSE_SIZE
        self.off_p = self.G * _GROUP_SIZE
        self.off_l = self.off_p + self.NP * _POSE_SIZE
        self.off_b = self.off_l + P * _PL_SIZE
        # observations
        self.oj = obs.photo_idx
        self.og = self.photo_group[self.oj]
        self.oi = obs.placement_idx
        assert obs.board_idx is not None  # filled in Observations.__post_init__
        self.ob = obs.board_idx
        self.on = self.photo_pose[self.oj]
        self.q = obs.local_xyz_m
        self.uv = obs.uv_px
        self.K = obs.n
        self.cnom = np.array([p.corner_m for p in self.placements], dtype=float).reshape(P, 2)
        self.ynom = np.radians([p.yaw_deg for p in self.placements]).reshape(P)
        # free mask
        free = np.zeros(self.n_full, dtype=bool)
        for g in range(self.G):
            free[g * _GROUP_SIZE : g * _GROUP_SIZE + 2] = True
            if self.fit_pp[g]:
                free[g * _GROUP_SIZE + 2 : g * _GROUP_SIZE + 4] = True
            if self.fit_k2[g]:
                free[g * _GROUP_SIZE + 4] = True
            if self.fit_sx[g]:
                free[g * _GROUP_SIZE + _SX] = True
        pose_seen = np.bincount(self.photo_pose[seen], minlength=self.NP) > 0
        for p in np.flatnonzero(pose_seen):  # an excluded photo's own pose: nothing to fit
            free[self.off_p + _POSE_SIZE * p : self.off_p + _POSE_SIZE * (p + 1)] = True
        for g in range(self.G):
            if not seen[self.photo_group == g].any():
                free[g * _GROUP_SIZE : (g + 1) * _GROUP_SIZE] = False
        board_seen = np.bincount(self.ob[self.ob >= 0], minlength=self.B) > 0 if self.K else np.zeros(self.B, bool)
        for b in np.flatnonzero(board_seen):
            if b not in self.rig.gauge_boards:
                free[self.off_b + _POSE_SIZE * b : self.off_b + _POSE_SIZE * (b + 1)] = True
        self.photo_seen = seen
        self.pose_seen = pose_seen
        self.anchors = sorted(set(int(a) for a in anchors))
        nh = 6 if options.fit_height_tilt else 3
        for i in range(P):
            if i not in self.anchors:
                free[self.off_l + i * _PL_SIZE : self.off_l + i * _PL_SIZE + nh] = True
        self.free_self = free
        self._build_priors()

    # ----------------------------------------------------------------------------- x0
    def initial_x(self) -> np.ndarray:
        x = np.zeros(self.n_full)
        for g in range(self.G):
            js = np.flatnonzero(self.photo_group == g)
            cams = [self.problem.photos[j].initial_camera for j in js]
            g0 = g * _GROUP_SIZE
            x[g0 + 0] = np.mean([c.f_mm for c in cams])
            x[g0 + 1] = np.mean([c.kappa1_per_mm2 for c in cams])
            x[g0 + 2 : g0 + 4] = self.pp0[g]
            x[g0 + 4] = np.mean([c.kappa2_per_mm4 for c in cams])
            x[g0 + _SX] = np.mean([c.sx for c in cams])
        for p in range(self.NP):
            x[self.off_p + _POSE_SIZE * p + 3 : self.off_p + _POSE_SIZE * (p + 1)] = self.t0[p]
        for b in range(self.B):
            x[self.off_b + _POSE_SIZE * b + 3 : self.off_b + _POSE_SIZE * (b + 1)] = self.t0b[b]
        if self.problem.initial_placements:
            start = {p.id: p for p in self.problem.initial_placements}
            for i, p in enumerate(self.placements):
                q = start.get(p.id)
                if q is not None and i not in self.anchors:
                    x[self.off_l + _PL_SIZE * i : self.off_l + _PL_SIZE * i + 2] = np.subtract(q.corner_m, self.cnom[i])
                    x[self.off_l + _PL_SIZE * i + 2] = np.radians(q.yaw_deg) - self.ynom[i]
        return x

    # ----------------------------------------------------------------------------- priors
    def _build_priors(self) -> None:
        o = self.options
        pls = self.placements
        idx = {p.id: i for i, p in enumerate(pls)}
        pitch = np.array([self.problem.target.pitch_length_m, self.problem.target.pitch_width_m])
        ep, eq, dn, yc, sxy, syaw = [], [], [], [], [], []
        for i, p in enumerate(pls):
            for a in p.adjoins:
                if a not in idx:
                    continue
                j = idx[a]
                if p.surveyed:
                    sm, sy = o.default_sigma_adjoin_m, o.default_sigma_adjoin_yaw_deg
                else:
                    sm = p.sigma_m if p.sigma_m is not None else o.default_sigma_adjoin_m
                    sy = p.sigma_yaw_deg if p.sigma_yaw_deg is not None else o.default_sigma_adjoin_yaw_deg
                d = self.cnom[i] - self.cnom[j]
                yaw_rel = self.ynom[i] - self.ynom[j]
                ycst = 0.0
                if p.surveyed or pls[j].surveyed:
                    rel = yaw_matrix(-pls[j].yaw_deg) @ d
                    rel = np.round(rel / pitch) * pitch
                    d = yaw_matrix(pls[j].yaw_deg) @ rel
                    snapped = np.round(yaw_rel / (np.pi / 2)) * (np.pi / 2)
                    ycst = yaw_rel - snapped
                ep.append(i), eq.append(j), dn.append(d), yc.append(ycst)
                sxy.append(sm), syaw.append(np.radians(sy))
        self.e_p = np.array(ep, dtype=int)
        self.e_q = np.array(eq, dtype=int)
        self.e_d = np.array(dn, dtype=float).reshape(-1, 2)
        self.e_yc = np.array(yc, dtype=float)
        self.e_sxy = np.array(sxy, dtype=float)
        self.e_syaw = np.array(syaw, dtype=float)
        si, ss, ssy = [], [], []
        for i, p in enumerate(pls):
            if p.surveyed:
                si.append(i)
                ss.append(p.sigma_m if p.sigma_m is not None else o.default_sigma_survey_m)
                ssy.append(
                    np.radians(p.sigma_yaw_deg if p.sigma_yaw_deg is not None else o.default_sigma_survey_yaw_deg)
                )
        self.s_i = np.array(si, dtype=int)
        self.s_sxy = np.array(ss, dtype=float)
        self.s_syaw = np.array(ssy, dtype=float)
        self.lens_g = np.flatnonzero(np.isfinite(self.f_nom)) if o.focal_prior_rel_std else np.zeros(0, dtype=int)
        self.lens_sig = (o.focal_prior_rel_std or 1.0) * self.f_nom[self.lens_g]
        self.pp_g = np.flatnonzero(self.fit_pp)
        self.sx_g = np.flatnonzero(self.free_self[np.arange(self.G) * _GROUP_SIZE + _SX])
        self.h_i = (
            np.array([i for i in range(self.P) if i not in self.anchors], dtype=int)
            if o.fit_height_tilt
            else np.zeros(0, dtype=int)
        )
        self.n_prior = (
            3 * len(self.e_p)
            + 3 * len(self.s_i)
            + len(self.lens_g)
            + 2 * len(self.pp_g)
            + 3 * len(self.h_i)
            + len(self.sx_g)
        )
        self.m = 2 * self.K + self.n_prior

    # ----------------------------------------------------------------------------- evaluation
    def _unpack(self, x):
        grp = x[: self.off_p].reshape(self.G, _GROUP_SIZE)
        pose = x[self.off_p : self.off_l].reshape(self.NP, _POSE_SIZE)
        pl = x[self.off_l : self.off_b].reshape(self.P, _PL_SIZE)
        return grp, pose, pl

    def board_x(self, x: np.ndarray) -> np.ndarray:
        """(B, 6) the boards' parameter blocks (w about the world axes, rad; t_world_board_m)."""
        return x[self.off_b :].reshape(self.B, _POSE_SIZE)

    def board_rotations(self, x: np.ndarray) -> np.ndarray:
        """(B, 3, 3) R_world_board at parameters x."""
        return rotvec_to_matrix(self.board_x(x)[:, :3]) @ self.R0b if self.B else np.zeros((0, 3, 3))

    def placement_x(self, x: np.ndarray) -> dict[int, np.ndarray]:
        """Each placement's parameter block (copies), by placement index (for :func:`_transfer_x`)."""
        return {i: x[self.off_l + _PL_SIZE * i : self.off_l + _PL_SIZE * (i + 1)].copy() for i in range(self.P)}

    def world_points(self, x: np.ndarray) -> np.ndarray:
        """(K, 3) world positions of all observed dots at parameters x."""
        _, _, pl = self._unpack(x)
        Pw = self.q.copy()
        has = self.oi >= 0
        i = self.oi[has]
        th = self.ynom[i] + pl[i, 2]
        c, s = np.cos(th), np.sin(th)
        qx, qy = self.q[has, 0], self.q[has, 1]
        rx, ry = c * qx - s * qy, s * qx + c * qy
        Pw[has, 0] = self.cnom[i, 0] + pl[i, 0] + rx
        Pw[has, 1] = self.cnom[i, 1] + pl[i, 1] + ry
        Pw[has, 2] = pl[i, 3] + pl[i, 4] * rx + pl[i, 5] * ry
        onb = self.ob >= 0
        if onb.any():
            b = self.ob[onb]
            Pw[onb] = np.einsum("kab,kb->ka", self.board_rotations(x)[b], self.q[onb]) + self.board_x(x)[b, 3:]
        return Pw

    def rotations(self, x: np.ndarray) -> np.ndarray:
        _, pose, _ = self._unpack(x)
        return rotvec_to_matrix(pose[:, :3]) @ self.R0

    def predict_px(self, x: np.ndarray) -> np.ndarray:
        """(K, 2) predicted pixels."""
        return self._eval(x, False)[0]

    def _eval(self, x, want_jac: bool, colmap=None):
        """Predicted pixels (K, 2) through the camera kernel and, with ``want_jac``, the whitened
        sparse Jacobian of :meth:`residuals` (rows, columns ``colmap`` of the full vector)."""
        grp, pose, pl = self._unpack(x)
        R = rotvec_to_matrix(pose[:, :3]) @ self.R0
        oj, og, oi, on = self.oj, self.og, self.oi, self.on
        Pw = self.world_points(x)
        gk = grp[og]
        proj = project_points(Pw, R[on], pose[on, 3:], gk[:, :_N_KERNEL], self.pix[oj], gk[:, _SX], jacobian=want_jac)
        pred = proj.uv_px
        if not want_jac:
            return pred, None
        K = self.K
        isig = (1.0 / self.obs_sigma_px())[:, None, None]
        # the kernel's rotation columns are a left perturbation: d/dw = d/d(left) J_l(w)
        d_w = proj.d_uv_d_pose[:, :, :3] @ so3_left_jacobian(pose[:, :3])[on]
        d_pose = np.concatenate([d_w, proj.d_uv_d_pose[:, :, 3:]], axis=2) * isig
        # placements
        has = oi >= 0
        i = oi[has]
        th = self.ynom[i] + pl[i, 2]
        c, s = np.cos(th), np.sin(th)
        qx, qy = self.q[has, 0], self.q[has, 1]
        rx, ry = c * qx - s * qy, s * qx + c * qy
        dP = np.zeros((int(has.sum()), 3, _PL_SIZE))
        dP[:, 0, 0] = 1.0
        dP[:, 1, 1] = 1.0
        dP[:, 0, 2] = -ry
        dP[:, 1, 2] = rx
        dP[:, 2, 2] = pl[i, 4] * (-ry) + pl[i, 5] * rx
        dP[:, 2, 3] = 1.0
        dP[:, 2, 4] = rx
        dP[:, 2, 5] = ry
        d_l = (proj.d_uv_d_point[has] * isig[has]) @ dP  # (Kp, 2, 6)

        rows2 = np.arange(2 * K).reshape(K, 2)
        rr, cc, vv = [], [], []

        def add(rows_k2, cols_kn, vals_k2n):
            nb = cols_kn.shape[1]
            rr.append(np.repeat(rows_k2[:, :, None], nb, axis=2).ravel())
            cc.append(np.repeat(cols_kn[:, None, :], 2, axis=1).ravel())
            vv.append(vals_k2n.ravel())

        d_intr = proj.d_uv_d_intrinsics
        sx_cols = np.arange(self.G) * _GROUP_SIZE + _SX
        if colmap is None or np.any(colmap[sx_cols] >= 0):  # the sx column (u = sx x_d / dx' + cx), if wanted
            d_intr = np.concatenate([d_intr, d_uv_d_sx(pred, gk[:, 2], gk[:, _SX])], axis=2)
        gcol = og[:, None] * _GROUP_SIZE + np.arange(d_intr.shape[2])[None, :]
        add(rows2, gcol, d_intr * isig)
        pcol = self.off_p + on[:, None] * _POSE_SIZE + np.arange(_POSE_SIZE)[None, :]
        add(rows2, pcol, d_pose)
        lcol = self.off_l + i[:, None] * _PL_SIZE + np.arange(_PL_SIZE)[None, :]
        add(rows2[has], lcol, d_l)
        onb = self.ob >= 0
        if onb.any():  # boards: p_w = R_b q + t_b, d p_w / d w_b = -[R_b q]x J_l(w_b), d p_w / d t_b = I
            b = self.ob[onb]
            wb = self.board_x(x)[:, :3]
            Rq = np.einsum("kab,kb->ka", self.board_rotations(x)[b], self.q[onb])
            dPb = np.zeros((int(onb.sum()), 3, _POSE_SIZE))
            dPb[:, :, :3] = -_skew_rows(Rq) @ so3_left_jacobian(wb)[b]
            dPb[:, 0, 3] = dPb[:, 1, 4] = dPb[:, 2, 5] = 1.0
            d_b = (proj.d_uv_d_point[onb] * isig[onb]) @ dPb
            bcol = self.off_b + b[:, None] * _POSE_SIZE + np.arange(_POSE_SIZE)[None, :]
            add(rows2[onb], bcol, d_b)
        pr, pcc, pv = self._prior_jac(x)
        rr.append(pr + 2 * K), cc.append(pcc), vv.append(pv)
        r = np.concatenate(rr)
        cidx = np.concatenate(cc)
        val = np.concatenate(vv)
        if colmap is None:
            colmap = np.arange(self.n_full)
        cm = colmap[cidx]
        keep = cm >= 0
        n_cols = int(colmap.max()) + 1 if colmap.size else 0
        J = sp.csr_matrix((val[keep], (r[keep], cm[keep])), shape=(self.m, n_cols))
        return pred, J

    def obs_sigma_px(self) -> np.ndarray:
        """(K,) each observation's std per axis, px: the global sigma times its photo's noise scale
        times its own dot scale (1 for an ordinary dot)."""
        return self.sigma * self.noise_scale * self.dot_scale

    def weighted_errors_px(self, x: np.ndarray) -> np.ndarray:
        """(K, 2) predicted minus measured pixels divided by each dot's own scale (px at the photo's
        noise: a doubtful dot's residual counts as much as its stated std allows)."""
        return (self.predict_px(x) - self.uv) / self.dot_scale[:, None]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        pred = self._eval(x, False)[0]
        rep = ((pred - self.uv) / self.obs_sigma_px()[:, None]).ravel()
        return np.concatenate([rep, self._prior_res(x)])

    def jacobian(self, x: np.ndarray, colmap: np.ndarray | None = None) -> sp.csr_matrix:
        return self._eval(x, True, colmap)[1]

    # ----------------------------------------------------------------------------- priors
    def _prior_res(self, x) -> np.ndarray:
        grp, _, pl = self._unpack(x)
        out = []
        if len(self.e_p):
            p, q = self.e_p, self.e_q
            dc = (self.cnom[p] + pl[p, :2]) - (self.cnom[q] + pl[q, :2])
            a = -pl[q, 2]
            c, s = np.cos(a), np.sin(a)
            rxy = np.column_stack([c * dc[:, 0] - s * dc[:, 1], s * dc[:, 0] + c * dc[:, 1]]) - self.e_d
            ryaw = pl[p, 2] - pl[q, 2] + self.e_yc
            out.append(np.column_stack([rxy / self.e_sxy[:, None], ryaw / self.e_syaw]).ravel())
        if len(self.s_i):
            i = self.s_i
            out.append(np.column_stack([pl[i, :2] / self.s_sxy[:, None], pl[i, 2] / self.s_syaw]).ravel())
        if len(self.lens_g):
            out.append((grp[self.lens_g, 0] - self.f_nom[self.lens_g]) / self.lens_sig)
        if len(self.pp_g):
            out.append(
                ((grp[self.pp_g, 2:4] - self.pp_prior[self.pp_g]) / self.options.sigma_principal_point_px).ravel()
            )
        if len(self.h_i):
            o = self.options
            sig = np.array([o.sigma_height_m, np.radians(o.sigma_tilt_deg), np.radians(o.sigma_tilt_deg)])
            out.append((pl[self.h_i, 3:6] / sig).ravel())
        if len(self.sx_g):
            out.append((grp[self.sx_g, _SX] - 1.0) / self.options.sigma_sx)
        return np.concatenate(out) if out else np.zeros(0)

    def _prior_jac(self, x):
        grp, _, pl = self._unpack(x)
        rr, cc, vv = [], [], []
        row = 0
        L = self.off_l
        if len(self.e_p):
            p, q = self.e_p, self.e_q
            E = len(p)
            dc = (self.cnom[p] + pl[p, :2]) - (self.cnom[q] + pl[q, :2])
            a = -pl[q, 2]
            c, s = np.cos(a), np.sin(a)
            base = row + 3 * np.arange(E)
            sx, sy = self.e_sxy, self.e_syaw
            # r_x = (c dx - s dy)/sx ; r_y = (s dx + c dy)/sx ; d/dpl[q,2] = -d/da
            ents = [
                (0, p, 0, c / sx),
                (0, p, 1, -s / sx),
                (1, p, 0, s / sx),
                (1, p, 1, c / sx),
                (0, q, 0, -c / sx),
                (0, q, 1, s / sx),
                (1, q, 0, -s / sx),
                (1, q, 1, -c / sx),
                (0, q, 2, -(-s * dc[:, 0] - c * dc[:, 1]) / sx),
                (1, q, 2, -(c * dc[:, 0] - s * dc[:, 1]) / sx),
                (2, p, 2, 1.0 / sy),
                (2, q, 2, -1.0 / sy),
            ]
            for dr, who, k, val in ents:
                rr.append(base + dr)
                cc.append(L + who * _PL_SIZE + k)
                vv.append(np.broadcast_to(val, (E,)).astype(float))
            row += 3 * E
        if len(self.s_i):
            i = self.s_i
            S = len(i)
            base = row + 3 * np.arange(S)
            for k, sig in ((0, self.s_sxy), (1, self.s_sxy), (2, self.s_syaw)):
                rr.append(base + k), cc.append(L + i * _PL_SIZE + k), vv.append(1.0 / sig)
            row += 3 * S
        if len(self.lens_g):
            g = self.lens_g
            rr.append(row + np.arange(len(g))), cc.append(g * _GROUP_SIZE), vv.append(1.0 / self.lens_sig)
            row += len(g)
        if len(self.pp_g):
            g = self.pp_g
            base = row + 2 * np.arange(len(g))
            for k in (0, 1):
                rr.append(base + k), cc.append(g * _GROUP_SIZE + 2 + k)
                vv.append(np.full(len(g), 1.0 / self.options.sigma_principal_point_px))
            row += 2 * len(g)
        if len(self.h_i):
            o = self.options
            sig = np.array([o.sigma_height_m, np.radians(o.sigma_tilt_deg), np.radians(o.sigma_tilt_deg)])
            i = self.h_i
            base = row + 3 * np.arange(len(i))
            for k in range(3):
                rr.append(base + k), cc.append(L + i * _PL_SIZE + 3 + k), vv.append(np.full(len(i), 1.0 / sig[k]))
            row += 3 * len(i)
        if len(self.sx_g):
            g = self.sx_g
            rr.append(row + np.arange(len(g))), cc.append(g * _GROUP_SIZE + _SX)
            vv.append(np.full(len(g), 1.0 / self.options.sigma_sx))
            row += len(g)
        if not rr:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(rr).astype(int), np.concatenate(cc).astype(int), np.concatenate(vv)

    # ----------------------------------------------------------------------------- outputs
    def cameras(self, x: np.ndarray) -> list[TsaiCamera]:
        """The camera of every photo in the WORLD frame (a board photo's too)."""
        grp, pose, _ = self._unpack(x)
        R = self.rotations(x)
        out = []
        for j, ph in enumerate(self.problem.photos):
            g = self.photo_group[j]
            p = self.photo_pose[j]
            out.append(
                ph.initial_camera.replace(
                    f_mm=grp[g, 0],
                    kappa1_per_mm2=grp[g, 1],
                    principal_point_px=(grp[g, 2], grp[g, 3]),
                    kappa2_per_mm4=grp[g, 4],
                    sx=grp[g, _SX],
                    R_cam_world=R[p],
                    t_cam_world_m=pose[p, 3:],
                )
            )
        return out

    def board_poses(self, x: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(R_world_board, t_world_board_m) of every board at parameters x."""
        Rb = self.board_rotations(x)
        return [(Rb[b], self.board_x(x)[b, 3:].copy()) for b in range(self.B)]

    def refined_placements(self, x: np.ndarray) -> list[Placement]:
        _, _, pl = self._unpack(x)
        out = []
        for i, p in enumerate(self.placements):
            out.append(
                Placement(
                    id=p.id,
                    kind=p.kind,
                    corner_m=tuple(self.cnom[i] + pl[i, :2]),
                    yaw_deg=float(np.degrees(self.ynom[i] + pl[i, 2])),
                    steps=p.steps,
                    adjoins=p.adjoins,
                    surveyed=p.surveyed,
                    sigma_m=p.sigma_m,
                    sigma_yaw_deg=p.sigma_yaw_deg,
                )
            )
        return out


def _transfer_x(old: _Model, x_old: np.ndarray, new: _Model, x_pl: dict) -> np.ndarray:
    """Carry parameters over to a rebuilt model (same photos; placements possibly split)."""
    x = np.zeros(new.n_full)
    x[: new.off_l] = x_old[: old.off_l]
    for i in range(new.P):
        v = x_pl.get(i)
        if v is not None:
            x[new.off_l + _PL_SIZE * i : new.off_l + _PL_SIZE * (i + 1)] = v
    x[new.off_b :] = x_old[old.off_b :]
    return x


def _skew_rows(v: np.ndarray) -> np.ndarray:
    """(K, 3, 3) cross-product matrices [v_k]x of the rows of v (K, 3)."""
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -v[:, 2], v[:, 1]
    S[:, 1, 0], S[:, 1, 2] = v[:, 2], -v[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -v[:, 1], v[:, 0]
    return S
