"""An independent exact maximum-likelihood solve of a domino survey, for bench/scale.py.

This is a reference, written apart from the product's solver on purpose: it shares none of
``core.calib`` (no observation builder, no model, no Jacobian, no LM, no Tsai). It reads the
survey dict itself, associates every grid dot with the dotted placement of its step that
contains it, projects with its own Tsai model (``p_c = R p_w + t``, ``X_u = f x_c / z_c``,
``X_u = X_d (1 + kappa1 r_d^2)`` inverted by Newton, ``u = X_d / dx + Cx``, ``v = Y_d / dy +
Cy``), differentiates by central finite differences over a colouring of the columns, and runs
plain Gauss-Newton with a sparse direct solve (SuperLU on J^T J) and a step-halving line search
until the Gauss-Newton decrement ``-g^T dx`` (twice the cost decrease the quadratic model
predicts, in chi^2 units) is below 1e-9: the exact optimum, whatever the problem size.

The cost is the documented one (docs/file_format.md, the joint solve in core/calib/network_solver.py's
docstring): pixel residuals whitened by one known sigma, the ``adjoins`` priors
``Rz(-dyaw_q) (c_p - c_q) - (c_p - c_q)_nominal`` (std ``sigma_m``) and ``dyaw_p - dyaw_q`` (std
``sigma_yaw_deg``), surveyed tiles' absolute priors, the weak lens prior ``(f - f_nominal) / (0.1
f_nominal)``, and the first placement held at its nominal pose (the gauge). The start is truth-free
and independent too: OpenCV ``solvePnP`` with the nominal lens on the nominal dot positions,
kappa1 = 0, placements at nominal.

Photos with ``fixed_pose: true`` and one ``camera_id`` are one camera (one block of 8 unknowns:
the camera did not move between them, docs/file_format.md); every other photo is its own camera.
Only what the benchmarks' surveys use is implemented (grids with ``points_px``, principal point
held, no surveyed tile, no ``camera_id`` without ``fixed_pose``): anything else raises.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.spatial.transform import Rotation

_CAM = 8  # w (3, rad), t (3, m), f (mm), kappa1 (mm^-2)
_PL = 3  # dx, dy (m), dyaw (rad)
_H = np.array([1e-6, 1e-6, 1e-6, 1e-5, 1e-5, 1e-5, 1e-5, 1e-6])  # finite-difference steps, camera (central: O(h^2))
_H_PL = np.array([1e-5, 1e-5, 1e-6])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return c, s


class ExactML:
    """The survey's ML problem (module docstring). ``solve()`` returns the optimum."""

    def __init__(self, survey: dict, sigma_px: float, focal_prior_rel_std: float = 0.1):
        t = survey.get("target", {})
        self.L = float(t.get("tile_length_m", 1.020))
        self.W = float(t.get("tile_width_m", 0.764))
        self.sigma = float(sigma_px)
        pls = survey["placements"]
        self.pl_ids = [p["id"] for p in pls]
        idx = {p["id"]: i for i, p in enumerate(pls)}
        self.P = len(pls)
        self.cnom = np.array([p["corner_m"] for p in pls], float)
        self.ynom = np.radians([float(p.get("yaw_deg", 0.0)) for p in pls])
        if any(p.get("kind", "dotted") not in ("dotted", "blank", "half_length", "half_width") for p in pls):
            raise ValueError("exact_ml: only dotted, blank and half tiles")  # (only dotted ones carry dots)
        # gauge: the first placement is held (no surveyed tiles in the benchmark's surveys)
        if any(p.get("surveyed") for p in pls):
            raise ValueError("exact_ml: surveyed tiles are not implemented")
        self.free_pl = np.arange(1, self.P)
        self.pl_col = np.full(self.P, -1)
        cams = survey["cameras"]
        # camera blocks: the photos of one fixed camera share one (camera_id); any other photo is its own
        self.photo_names = [c["name"] for c in cams]
        self.names, self.photo_block = [], []
        for c in cams:
            if c.get("camera_id") and not c.get("fixed_pose"):
                raise ValueError(f"exact_ml: camera {c['name']}: camera_id without fixed_pose is not implemented")
            key = c["camera_id"] if c.get("fixed_pose") and c.get("camera_id") else c["name"]
            if key not in self.names:
                self.names.append(key)
            self.photo_block.append(self.names.index(key))
        self.M = len(self.names)
        self.pl_col[self.free_pl] = self.M * _CAM + _PL * np.arange(self.free_pl.size)
        self.n = self.M * _CAM + _PL * self.free_pl.size
        # adjoin edges
        ep, eq, sm, sy = [], [], [], []
        for i, p in enumerate(pls):
            for a in p.get("adjoins", ()):
                ep.append(i), eq.append(idx[a])
                (
                    sm.append(float(p.get("sigma_m") or 0.0012)),
                    sy.append(np.radians(float(p.get("sigma_yaw_deg") or 0.05))),
                )
        self.ep, self.eq = np.array(ep, int), np.array(eq, int)
        self.esm, self.esy = np.array(sm), np.array(sy)
        # dots: owning placement and tile-local position
        by_step: dict = {}
        for i, p in enumerate(pls):
            if p.get("kind", "dotted") == "dotted":
                for s in p["steps"]:
                    by_step.setdefault(int(s), []).append(i)
        oj, oi, qx, qy, uu, vv = [], [], [], [], [], []
        self.pix = np.zeros((self.M, 2))
        self.pp = np.zeros((self.M, 2))
        self.fnom = np.zeros(self.M)
        self.size = [None] * self.M
        for jp, c in enumerate(cams):
            if "points_px" not in c or "grid" not in c or c.get("fit_principal_point"):
                raise ValueError(f"exact_ml: camera {c['name']}: only grids with points_px, principal point held")
            j = self.photo_block[jp]
            g = c["grid"]
            w, h = c["image_size_px"]
            lens = ((int(w), int(h)), tuple(c["pixel_size_mm"]), float(c["focal_length_mm"]))
            if self.size[j] is not None and lens != (self.size[j], tuple(self.pix[j]), self.fnom[j]):
                raise ValueError(f"exact_ml: camera {c['name']}: a fixed camera's photos differ in lens or size")
            self.size[j] = (int(w), int(h))
            self.pix[j] = c["pixel_size_mm"]
            self.pp[j] = c.get("principal_point_px") or ((w - 1) / 2.0, (h - 1) / 2.0)
            self.fnom[j] = float(c["focal_length_mm"])
            cand = by_step[int(c["step"])]
            uv = np.asarray(c["points_px"], float)
            for r in range(g["rows"]):
                for cc in range(g["cols"]):
                    xy = np.asarray(g["origin_m"]) + r * np.asarray(g["row_step_m"]) + cc * np.asarray(g["col_step_m"])
                    m = uv[r * g["cols"] + cc]
                    if not np.all(np.isfinite(m)):
                        continue
                    for i in cand:
                        co, si = _rz(-self.ynom[i])
                        d = xy - self.cnom[i]
                        lx, ly = co * d[0] - si * d[1], si * d[0] + co * d[1]
                        if -1e-9 <= lx <= self.L + 1e-9 and -1e-9 <= ly <= self.W + 1e-9:
                            break
                    else:
                        raise ValueError(f"exact_ml: camera {c['name']} dot ({r}, {cc}) lies on no dotted tile")
                    oj.append(j), oi.append(i), qx.append(lx), qy.append(ly), uu.append(m[0]), vv.append(m[1])
        self.oj, self.oi = np.array(oj), np.array(oi)
        self.qx, self.qy = np.array(qx), np.array(qy)
        self.uv = np.column_stack([uu, vv])
        self.K = len(oj)
        self.sig_f = focal_prior_rel_std * self.fnom
        self.m = 2 * self.K + 3 * len(self.ep) + self.M
        self._structure()

    # ------------------------------------------------------------------ model
    def unpack(self, x):
        cam = x[: self.M * _CAM].reshape(self.M, _CAM)
        d = np.zeros((self.P, _PL))
        d[self.free_pl] = x[self.M * _CAM :].reshape(-1, _PL)
        return cam, d

    def rotations(self, cam):
        return Rotation.from_rotvec(cam[:, :3]).as_matrix() @ self.R0

    def residuals(self, x):
        cam, d = self.unpack(x)
        R = self.rotations(cam)
        c = self.cnom + d[:, :2]
        yaw = self.ynom + d[:, 2]
        co, si = np.cos(yaw[self.oi]), np.sin(yaw[self.oi])
        pw = np.column_stack(
            [c[self.oi, 0] + co * self.qx - si * self.qy, c[self.oi, 1] + si * self.qx + co * self.qy, np.zeros(self.K)]
        )
        pc = np.einsum("kab,kb->ka", R[self.oj], pw) + cam[self.oj, 3:6]
        f, k = cam[self.oj, 6], cam[self.oj, 7]
        xu, yu = f * pc[:, 0] / pc[:, 2], f * pc[:, 1] / pc[:, 2]
        ru = np.hypot(xu, yu)
        rd = ru.copy()
        for _ in range(30):  # r_d + kappa1 r_d^3 = r_u (barrel lenses: one root)
            rd = rd - (rd + k * rd**3 - ru) / (1.0 + 3.0 * k * rd**2)
        s = np.where(ru > 0, rd / np.where(ru > 0, ru, 1.0), 1.0)
        u = xu * s / self.pix[self.oj, 0] + self.pp[self.oj, 0]
        v = yu * s / self.pix[self.oj, 1] + self.pp[self.oj, 1]
        rpix = np.column_stack([u - self.uv[:, 0], v - self.uv[:, 1]]).ravel() / self.sigma
        p, q = self.ep, self.eq
        dc = c[p] - c[q]
        ca, sa = np.cos(-d[q, 2]), np.sin(-d[q, 2])
        dn = self.cnom[p] - self.cnom[q]
        rx = (ca * dc[:, 0] - sa * dc[:, 1] - dn[:, 0]) / self.esm
        ry = (sa * dc[:, 0] + ca * dc[:, 1] - dn[:, 1]) / self.esm
        ryaw = (d[p, 2] - d[q, 2]) / self.esy
        rprior = np.column_stack([rx, ry, ryaw]).ravel()
        rlens = (cam[:, 6] - self.fnom) / self.sig_f
        return np.concatenate([rpix, rprior, rlens])

    def cost(self, x) -> float:
        r = self.residuals(x)
        return 0.5 * float(r @ r)

    # ------------------------------------------------------------------ finite-difference Jacobian
    def _structure(self):
        """Nonzero (row, column) pairs and a colouring: columns of one colour share no row."""
        rows, cols, colour = [], [], np.zeros(self.n, int)
        pix_rows = [[] for _ in range(self.M)]
        pl_rows = [[] for _ in range(self.P)]
        for kk in range(self.K):
            pix_rows[self.oj[kk]] += [2 * kk, 2 * kk + 1]
            pl_rows[self.oi[kk]] += [2 * kk, 2 * kk + 1]
        r0 = 2 * self.K
        for e in range(len(self.ep)):
            for i in (self.ep[e], self.eq[e]):
                pl_rows[i] += [r0 + 3 * e, r0 + 3 * e + 1, r0 + 3 * e + 2]
        lens0 = r0 + 3 * len(self.ep)
        for j in range(self.M):
            for a in range(_CAM):
                col = j * _CAM + a
                rr = pix_rows[j] + ([lens0 + j] if a == 6 else [])
                rows += rr
                cols += [col] * len(rr)
                colour[col] = a
        # placements: greedy colouring of the conflict graph (shared rows)
        row_owner: dict[int, list[int]] = {}
        for i in self.free_pl:
            for r in pl_rows[i]:
                row_owner.setdefault(r, []).append(int(i))
        pl_colour = np.full(self.P, -1)
        for i in self.free_pl:
            used = {pl_colour[o] for r in pl_rows[i] for o in row_owner[r] if pl_colour[o] >= 0}
            cidx = 0
            while cidx in used:
                cidx += 1
            pl_colour[i] = cidx
            for a in range(_PL):
                col = self.pl_col[i] + a
                rr = sorted(set(pl_rows[i]))
                rows += rr
                cols += [col] * len(rr)
                colour[col] = _CAM + _PL * cidx + a
        self.rows, self.cols = np.array(rows), np.array(cols)
        self.colour = colour
        self.n_colours = int(colour.max()) + 1
        self.h = np.concatenate([np.tile(_H, self.M), np.tile(_H_PL, self.free_pl.size)])

    def jacobian(self, x):
        vals = np.zeros(self.rows.size)
        col_colour = self.colour[self.cols]
        for g in range(self.n_colours):
            in_g = self.colour == g
            step = np.where(in_g, self.h, 0.0)
            d = (self.residuals(x + step) - self.residuals(x - step)) / 2.0
            sel = col_colour == g
            vals[sel] = d[self.rows[sel]] / self.h[self.cols[sel]]
        return sp.csr_matrix((vals, (self.rows, self.cols)), shape=(self.m, self.n))

    # ------------------------------------------------------------------ start and solve
    def start(self) -> np.ndarray:
        """Truth-free start: solvePnP (nominal K, no distortion) on the nominal dots; placements nominal."""
        self.R0 = np.zeros((self.M, 3, 3))
        x = np.zeros(self.n)
        for j in range(self.M):
            m = self.oj == j
            i = self.oi[m]
            co, si = np.cos(self.ynom[i]), np.sin(self.ynom[i])
            pw = np.column_stack(
                [
                    self.cnom[i, 0] + co * self.qx[m] - si * self.qy[m],
                    self.cnom[i, 1] + si * self.qx[m] + co * self.qy[m],
                    np.zeros(m.sum()),
                ]
            )
            fx, fy = self.fnom[j] / self.pix[j]
            K = np.array([[fx, 0, self.pp[j, 0]], [0, fy, self.pp[j, 1]], [0, 0, 1.0]])
            ok, rvec, tvec = cv2.solvePnP(pw, self.uv[m], K, np.zeros(5), flags=cv2.SOLVEPNP_ITERATIVE)
            if not ok:
                raise RuntimeError(f"exact_ml: solvePnP failed for {self.names[j]}")
            self.R0[j] = cv2.Rodrigues(rvec)[0]
            x[j * _CAM + 3 : j * _CAM + 6] = tvec.ravel()
            x[j * _CAM + 6] = self.fnom[j]
        return x

    def solve(self, *, tol_decrement: float = 1e-9, stalled_decrement: float = 1e-3, max_iterations: int = 200) -> dict:
        """Gauss-Newton to the exact optimum. Returns x, cost, iterations, converged, decrement
        (the last Gauss-Newton decrement, chi^2 units), time_s, cpu_s.

        Converged: a step with a decrement below ``tol_decrement``, or a step along which the
        cost cannot decrease at all (float precision of a large cost: the finite-difference
        Jacobian's round-off) while the decrement is below ``stalled_decrement``."""
        t0, c0 = time.perf_counter(), time.process_time()
        x = self.start()
        cost = self.cost(x)
        converged, iterations, dec = False, 0, float("inf")
        for it in range(1, max_iterations + 1):
            iterations = it
            r = self.residuals(x)
            J = self.jacobian(x).tocsc()
            g = J.T @ r
            N = (J.T @ J).tocsc()
            dx = -splu(N, permc_spec="MMD_AT_PLUS_A").solve(g)
            dec = float(-g @ dx)
            a = 1.0
            for _ in range(40):
                c_new = self.cost(x + a * dx)
                if c_new <= cost:
                    break
                a *= 0.5
            else:  # no decrease along the step at all: the cost is at its float precision
                converged = dec < stalled_decrement
                break
            x, cost = x + a * dx, c_new
            if dec < tol_decrement:  # the whole Gauss-Newton step is below 1e-9 chi^2 (sqrt: 3e-5 sigma)
                converged = True
                break
        return {
            "x": x,
            "cost": cost,
            "iterations": iterations,
            "converged": converged,
            "decrement": dec,
            "time_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
        }

    # ------------------------------------------------------------------ conversions
    def cameras(self, x) -> list[dict]:
        """Per camera: R_cam_world, t_cam_world_m, f_mm, kappa1_per_mm2, principal_point_px, sizes."""
        cam, _ = self.unpack(x)
        R = self.rotations(cam)
        return [
            {
                "R_cam_world": R[j],
                "t_cam_world_m": cam[j, 3:6].copy(),
                "f_mm": float(cam[j, 6]),
                "kappa1_per_mm2": float(cam[j, 7]),
                "principal_point_px": tuple(self.pp[j]),
                "pixel_size_mm": tuple(self.pix[j]),
                "image_size_wh": self.size[j],
            }
            for j in range(self.M)
        ]

    def photo_cameras(self, x) -> dict:
        """{photo name: its camera (as :meth:`cameras`)}: the photos of a fixed camera share one."""
        cams = self.cameras(x)
        return {name: cams[j] for name, j in zip(self.photo_names, self.photo_block)}

    def x_from_result(self, result: dict) -> np.ndarray:
        """This problem's parameter vector at a result.json's answer (to price it with this cost)."""
        x = np.zeros(self.n)
        by_name = {c["name"]: c for c in result["cameras"]}
        first_photo = {}
        for name, j in zip(self.photo_names, self.photo_block):
            first_photo.setdefault(j, name)
        for j in range(self.M):
            c = by_name[first_photo[j]]
            R = np.asarray(c["R_cam_world"], float)
            x[j * _CAM : j * _CAM + 3] = Rotation.from_matrix(R @ self.R0[j].T).as_rotvec()
            x[j * _CAM + 3 : j * _CAM + 6] = c["t_cam_world_m"]
            x[j * _CAM + 6] = c["f_mm"]
            x[j * _CAM + 7] = c.get("kappa1_per_mm2", 0.0)
        pls = {p["id"]: p for p in result.get("placements", [])}
        for i in self.free_pl:
            p = pls[self.pl_ids[i]]
            x[self.pl_col[i] : self.pl_col[i] + 2] = np.subtract(p["corner_m"], self.cnom[i])
            x[self.pl_col[i] + 2] = np.radians(p["yaw_deg"]) - self.ynom[i]
        return x
