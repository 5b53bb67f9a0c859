"""Joint network solver (Pedersini et al. 1999 MVMC self-calibration on Olsen-Hoover domino tiles).

Synthetic ground truth from core.sim.synthetic.network only; tolerances come from the injected
noise (pixel sigma, placement sigmas) or from float precision for noise-free data.
"""

import dataclasses

import numpy as np
import pytest

from domino_grid.core.calib.network.model import _GROUP_SIZE
from domino_grid.core.calib.network_solver import (
    NetworkOptions,
    NetworkPhoto,
    NetworkProblem,
    _gauge_anchors,
    _Model,
    pnp_initial_camera,
    predict_network,
    solve_network,
)
from domino_grid.core.calib.observations import PhotoPoints, build_observations
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
from domino_grid.core.errors import CalibrationError, InputError
from domino_grid.core.geometry.camera_model import TsaiCamera
from domino_grid.core.sim.synthetic import inject_knocked_tile, inject_relaid_photo, simulated_site
from domino_grid.core.target import GridSpec, Placement

SIGMA_PX = 0.15


def tsai_init(net, exact=False):
    """Per-photo initial cameras: Tsai's coplanar method on the nominal positions (SVSC), OpenCV
    solvePnP with the nominal lens where Tsai refuses the view."""
    cams = []
    for j, ph in enumerate(net.photos):
        uv = ph.points_px_true if exact else ph.points_px
        try:
            r = calibrate_coplanar(
                net.nominal_world_points(j),
                uv,
                image_size_wh=ph.camera_true.image_size_wh,
                pixel_size_mm=ph.camera_true.pixel_size_mm,
                options=TsaiOptions(focal_length_mm=ph.focal_length_mm, check_outliers=False, multistart=False),
            )
            cams.append(r.camera)
        except CalibrationError:
            cams.append(
                pnp_initial_camera(
                    net.nominal_world_points(j),
                    uv,
                    f_mm=ph.focal_length_mm,
                    pixel_size_mm=ph.camera_true.pixel_size_mm,
                    image_size_wh=ph.camera_true.image_size_wh,
                )
            )
    return cams


def placement_errors_m(net, res):
    true = {p.id: p for p in net.placements_true}
    return np.array([np.subtract(p.corner_m, true[p.id].corner_m) for p in res.placements if p.id in true])


# --------------------------------------------------------------------------- observations
def test_observations_assign_dots_to_step_placements():
    net = simulated_site(4, seed=1, sigma_px=0.0)
    photos = [PhotoPoints(ph.name, ph.points_px, ph.grid, None, ph.step) for ph in net.photos]
    obs = build_observations(photos, net.placements_nominal, net.target)
    assert obs.n == 4 * 16
    # every dot's placement lies in the photo's step, and its local coordinate is a tile dot
    dots = net.target.dot_centres_local_m("dotted")
    for k in range(obs.n):
        p = net.placements_nominal[obs.placement_idx[k]]
        assert obs.photo_steps[obs.photo_idx[k]] in p.steps
        assert np.min(np.linalg.norm(dots - obs.local_xyz_m[k, :2], axis=1)) < 1e-12
        world = p.local_to_world_m(obs.local_xyz_m[k, :2][None])[0]
        j = obs.photo_idx[k]
        r, c = obs.rc[k]
        assert np.allclose(world, net.photos[j].grid.points_world_m()[r * 4 + c, :2], atol=1e-9)
    # a missing dot is left out
    pts = net.photos[0].points_px.copy()
    pts[5] = np.nan
    photos[0] = PhotoPoints(net.photos[0].name, pts, net.photos[0].grid, None, 0)
    assert build_observations(photos, net.placements_nominal, net.target).n == 4 * 16 - 1


def test_observations_dot_on_no_placement_names_camera_dot_and_step():
    net = simulated_site(4, seed=1)
    ph = net.photos[1]
    photos = [PhotoPoints(p.name, p.points_px, p.grid, None, p.step) for p in net.photos]
    photos[1] = PhotoPoints(ph.name, ph.points_px, ph.grid, None, 3)  # wrong step: its tiles are gone
    with pytest.raises(InputError) as e:
        build_observations(photos, net.placements_nominal, net.target)
    msg = str(e.value)
    assert ph.name in msg and "step 3" in msg and "dot (" in msg
    # overlapping placements in one step
    pls = list(net.placements_nominal)
    pls.append(dataclasses.replace(pls[1], id="dup"))
    with pytest.raises(InputError, match="several placements"):
        build_observations(
            [PhotoPoints(p.name, p.points_px, p.grid, None, p.step) for p in net.photos], pls, net.target
        )


def test_observations_accept_a_surveyed_tile_measured_off_its_plan_by_the_chain_drift():
    """A surveyed tile's pose is where the crew measured it, cm off the plan the grid is drawn in
    after a long chain; its dots still get their local coordinates, and only an implausible offset
    is refused (naming the tile's measurement, not the grid)."""
    net = simulated_site(4, seed=1, sigma_px=0.0)
    photos = [PhotoPoints(ph.name, ph.points_px, ph.grid, None, ph.step) for ph in net.photos]
    pls = list(net.placements_nominal)
    i = next(k for k, p in enumerate(pls) if p.steps == (1,))

    def moved(dx_m, surveyed):
        out = list(pls)
        out[i] = dataclasses.replace(
            pls[i],
            corner_m=(pls[i].corner_m[0] + dx_m, pls[i].corner_m[1]),
            yaw_deg=pls[i].yaw_deg + 0.3,
            surveyed=surveyed,
        )
        return out

    obs = build_observations(photos, moved(0.11, True), net.target)
    ref = build_observations(photos, pls, net.target)
    assert obs.n == ref.n
    np.testing.assert_array_equal(obs.placement_idx, ref.placement_idx)
    np.testing.assert_allclose(obs.local_xyz_m, ref.local_xyz_m, atol=1e-12)
    with pytest.raises(InputError, match="do not match the tile lattice"):
        build_observations(photos, moved(0.11, False), net.target)
    with pytest.raises(InputError, match="measured corner_m"):
        build_observations(photos, moved(0.18, True), net.target)


# --------------------------------------------------------------------------- Jacobian
def test_analytic_jacobian_matches_finite_differences():
    net = simulated_site(4, seed=2, photos_per_camera=2, pp_std_px=3.0)
    prob = net.problem(tsai_init(net), fit_principal_point=True)
    opts = NetworkOptions(fit_height_tilt=True)
    obs = build_observations(prob.photos, prob.placements, prob.target)
    anchors, _ = _gauge_anchors(prob, obs, list(prob.placements))
    m = _Model(prob, obs, list(prob.placements), opts, SIGMA_PX, anchors)
    rng = np.random.default_rng(0)
    x = m.initial_x()
    x[m.off_p : m.off_l] += rng.normal(0, 0.05, m.off_l - m.off_p)  # rotations away from 0
    x[m.off_l :] += rng.normal(0, 2e-3, x.size - m.off_l)
    x[1 : m.off_p : _GROUP_SIZE] = 0.003  # kappa1
    J = m.jacobian(x).toarray()
    Jn = np.zeros_like(J)
    for c in range(x.size):
        h = 1e-6 * max(1.0, abs(x[c]))
        xp, xm = x.copy(), x.copy()
        xp[c] += h
        xm[c] -= h
        Jn[:, c] = (m.residuals(xp) - m.residuals(xm)) / (2 * h)
    assert np.max(np.abs(J - Jn)) < 1e-6 * np.max(np.abs(J))


# --------------------------------------------------------------------------- recovery
def test_exact_recovery_noise_free_with_placement_errors():
    # overlapping views: every placement is seen in two steps, so the data alone fix them
    net = simulated_site(6, seed=4, shape="corridor", advance=1, sigma_px=0.0)
    prob = net.problem(tsai_init(net, exact=True))
    res = solve_network(prob, NetworkOptions(sigma_px=1e-5))
    assert not res.faults
    true_c = np.array([c.position_m for c in net.true_cameras()])
    est_c = np.array([c.position_m for c in res.cameras])
    assert np.max(np.abs(est_c - true_c)) < 1e-6
    assert np.max(np.abs(placement_errors_m(net, res))) < 1e-7
    for c_est, c_true in zip(res.cameras, net.true_cameras()):
        assert abs(c_est.f_mm - c_true.f_mm) < 1e-6
        assert abs(c_est.kappa1_per_mm2 - c_true.kappa1_per_mm2) < 1e-7
    assert res.rms_px_total < 1e-6
    # the placements really moved: nominal was mm off
    assert np.max(np.abs(res.corrections_mm)) > 1.0


def test_noisy_recovery_within_predicted_uncertainty():
    net = simulated_site(12, seed=5, n_surveyed=4, close_loop=True, sigma_px=SIGMA_PX)
    res = solve_network(net.problem(tsai_init(net)))
    assert res.sigma_estimated
    assert abs(res.sigma_px - SIGMA_PX) / SIGMA_PX < 0.2
    cov = res.covariance
    z_pl = placement_errors_m(net, res) / cov.placement_std_m
    true_c = np.array([c.position_m for c in net.true_cameras()])
    z_cam = (np.array([c.position_m for c in res.cameras]) - true_c) / cov.camera_centre_std_m
    # errors consistent with the a-posteriori std: nothing beyond 4.5 sigma, overall RMS ~ 1
    assert np.max(np.abs(z_pl)) < 4.5 and np.max(np.abs(z_cam)) < 4.5
    assert 0.3 < np.sqrt(np.mean(z_pl**2)) < 2.0
    # and the joint solve beats the nominal placements
    nominal_err = np.array(
        [np.subtract(n.corner_m, t.corner_m) for n, t in zip(net.placements_nominal, net.placements_true)]
    )
    assert np.sqrt(np.mean(placement_errors_m(net, res) ** 2)) < 0.7 * np.sqrt(np.mean(nominal_err**2))


# --------------------------------------------------------------------------- faults
def test_knocked_tile_is_flagged_and_split():
    net = simulated_site(6, seed=6, shape="corridor", advance=1, sigma_px=SIGMA_PX)
    shared = next(p for p in net.placements_nominal if p.steps == (2, 3))
    bad = inject_knocked_tile(net, shared.id, from_step=3, offset_m=(0.015, -0.01), yaw_deg=0.8, seed=1)
    res = solve_network(bad.problem(tsai_init(bad)), NetworkOptions(sigma_px=SIGMA_PX))
    kinds = [f.kind for f in res.faults]
    assert "placement" in kinds, [f.message for f in res.faults]
    f = next(f for f in res.faults if f.kind == "placement")
    assert f.placement == shared.id and shared.id in f.message and "cam03" in f.message
    assert f"{shared.id}@3" in [p.id for p in res.placements]
    # after the split the data are consistent again
    assert res.rms_px_total < 1.3 * SIGMA_PX * np.sqrt(2)
    moved = res.placement(f"{shared.id}@3")
    assert (
        np.hypot(
            moved.corner_m[0] - res.placement(shared.id).corner_m[0] - 0.015,
            moved.corner_m[1] - res.placement(shared.id).corner_m[1] + 0.01,
        )
        < 0.004
    )


def test_wrong_step_photo_is_flagged_and_excluded():
    net = simulated_site(6, seed=7, shape="corridor", advance=1, sigma_px=SIGMA_PX)
    bad = inject_relaid_photo(net, "cam02", sigma_m=0.03, sigma_yaw_deg=1.5, seed=2)
    res = solve_network(bad.problem(tsai_init(bad)), NetworkOptions(sigma_px=SIGMA_PX))
    photo_faults = [f for f in res.faults if f.kind == "photo"]
    assert [f.photo for f in photo_faults] == ["cam02"], [f.message for f in res.faults]
    assert "step 2" in photo_faults[0].message
    assert res.photo_status[2] == "excluded" and res.photo_status.count("ok") == 5
    assert not res.used[2].any()


def test_single_bad_dot_is_flagged():
    net = simulated_site(6, seed=8, shape="corridor", advance=1, sigma_px=SIGMA_PX)
    ph = net.photos[3]
    pts = ph.points_px.copy()
    pts[6] += (4.0, -3.0)
    bad = dataclasses.replace(net, photos=net.photos[:3] + (dataclasses.replace(ph, points_px=pts),) + net.photos[4:])
    res = solve_network(bad.problem(tsai_init(bad)), NetworkOptions(sigma_px=SIGMA_PX))
    dots = [f for f in res.faults if f.kind == "dot"]
    assert len(dots) == 1 and dots[0].photo == "cam03"
    r, c = divmod(6, 4)
    assert dots[0].rc == (r, c) and f"({r}, {c})" in dots[0].message
    assert not res.used[3][6] and res.used[3].sum() == 15


# --------------------------------------------------------------------------- gauge
def _moved(net, problem, angle_deg, shift):
    """The same problem in a world frame rotated by angle_deg about +Z and shifted."""
    a = np.radians(angle_deg)
    R2 = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    R3 = np.eye(3)
    R3[:2, :2] = R2
    T = np.array([shift[0], shift[1], 0.0])
    pls = tuple(
        dataclasses.replace(p, corner_m=tuple(R2 @ p.corner_m + shift), yaw_deg=p.yaw_deg + angle_deg)
        for p in problem.placements
    )
    photos = []
    for ph in problem.photos:
        g = ph.grid
        grid = GridSpec(
            g.rows, g.cols, tuple(R2 @ g.origin_m + shift), tuple(R2 @ g.row_step_m), tuple(R2 @ g.col_step_m)
        )
        c = ph.initial_camera
        R = c.R_cam_world @ R3.T
        cam = c.replace(R_cam_world=R, t_cam_world_m=c.t_cam_world_m - R @ T)
        photos.append(dataclasses.replace(ph, grid=grid, initial_camera=cam))
    return dataclasses.replace(problem, photos=tuple(photos), placements=pls), R3, T


def test_gauge_moving_the_nominal_frame_moves_the_solution_rigidly():
    net = simulated_site(6, seed=9, sigma_px=SIGMA_PX)
    prob = net.problem(tsai_init(net))
    opts = NetworkOptions(sigma_px=SIGMA_PX)
    a = solve_network(prob, opts)
    moved, R3, T = _moved(net, prob, 33.0, (4.0, -2.5))
    b = solve_network(moved, opts)
    ca = np.array([c.position_m for c in a.cameras]) @ R3.T + T
    cb = np.array([c.position_m for c in b.cameras])
    assert np.max(np.abs(ca - cb)) < 1e-7
    assert np.allclose(a.cost, b.cost, rtol=1e-9)
    assert np.allclose(a.covariance.camera_centre_std_m[:, 2], b.covariance.camera_centre_std_m[:, 2], rtol=1e-5)


def test_gauge_another_anchor_changes_nothing_relative():
    net = simulated_site(6, seed=10, sigma_px=SIGMA_PX)
    init = tsai_init(net)
    opts = NetworkOptions(sigma_px=SIGMA_PX)
    a = solve_network(net.problem(init), opts)
    b = solve_network(net.problem(init, anchor_id="t09"), opts)
    assert a.anchor_ids == ("t00",) and b.anchor_ids == ("t09",)
    assert np.allclose(a.cost, b.cost, rtol=1e-8)

    def rel(res, i, j):
        pi, pj = res.placements[i], res.placements[j]
        R = np.array(
            [
                [np.cos(np.radians(pj.yaw_deg)), np.sin(np.radians(pj.yaw_deg))],
                [-np.sin(np.radians(pj.yaw_deg)), np.cos(np.radians(pj.yaw_deg))],
            ]
        )
        return np.r_[R @ np.subtract(pi.corner_m, pj.corner_m), pi.yaw_deg - pj.yaw_deg]

    for i in range(1, len(a.placements)):
        assert np.allclose(rel(a, i, 0), rel(b, i, 0), atol=1e-8)
    # camera-to-camera distances are frame independent
    pa = np.array([c.position_m for c in a.cameras])
    pb = np.array([c.position_m for c in b.cameras])
    da = np.linalg.norm(pa[:, None] - pa[None], axis=2)
    db = np.linalg.norm(pb[:, None] - pb[None], axis=2)
    assert np.max(np.abs(da - db)) < 1e-7
    # the anchor has zero std, the other one does not
    assert b.covariance.placement_std_m[9].max() == 0.0 and a.covariance.placement_std_m[9].min() > 0


# --------------------------------------------------------------------------- uncertainty
def test_predicted_std_matches_monte_carlo():
    """Pedersini Eq. 10 against the spread of the estimates over independent sites: the
    placement errors (drawn from the priors) and the pixel noise both vary."""
    z_pl, z_cam, ratio = [], [], []
    for seed in range(24):
        net = simulated_site(4, seed=100 + seed, sigma_px=SIGMA_PX, close_loop=True)
        init = tsai_init(net)
        # the true principal point is the image centre and the true sx 1, where the solve holds them: exact
        # (no consider share; the prediction's default)
        opts = NetworkOptions(sigma_px=SIGMA_PX, detect_faults=False, held_principal_point_std_px=0.0, held_sx_std=0.0)
        res = solve_network(net.problem(init), opts)
        cov = res.covariance
        z_pl.append((placement_errors_m(net, res) / np.where(cov.placement_std_m > 0, cov.placement_std_m, 1))[1:])
        true_c = np.array([c.position_m for c in net.true_cameras()])
        z_cam.append((np.array([c.position_m for c in res.cameras]) - true_c) / cov.camera_centre_std_m)
        if seed < 3:  # prediction from the plan alone (planned = true cameras, nominal tiles)
            pred = predict_network(net.problem(net.true_cameras(), measured=False), SIGMA_PX)
            ratio.append(pred.camera_centre_std_m / cov.camera_centre_std_m)
            ratio.append(pred.placement_std_m[1:] / cov.placement_std_m[1:])
    rms_pl = np.sqrt(np.mean(np.concatenate(z_pl) ** 2))
    rms_cam = np.sqrt(np.mean(np.concatenate(z_cam) ** 2))
    assert 0.8 < rms_pl < 1.2, rms_pl
    assert 0.8 < rms_cam < 1.2, rms_cam
    r = np.concatenate([x.ravel() for x in ratio])
    assert np.all(np.abs(r - 1) < 0.1), r


def test_pnp_initialisation_converges_to_the_same_optimum():
    net = simulated_site(4, seed=11, sigma_px=SIGMA_PX)
    init_pnp = [
        pnp_initial_camera(
            net.nominal_world_points(j),
            ph.points_px,
            f_mm=6.0,
            pixel_size_mm=ph.camera_true.pixel_size_mm,
            image_size_wh=ph.camera_true.image_size_wh,
        )
        for j, ph in enumerate(net.photos)
    ]
    opts = NetworkOptions(sigma_px=SIGMA_PX)
    a = solve_network(net.problem(tsai_init(net)), opts)
    b = solve_network(net.problem(init_pnp), opts)
    assert np.isclose(a.cost, b.cost, rtol=1e-8)
    assert np.max(np.abs(np.array([c.position_m for c in a.cameras]) - [c.position_m for c in b.cameras])) < 1e-6


def test_fixed_world_points_without_placements():
    net = simulated_site(2, seed=12, shape="corridor", sigma_px=SIGMA_PX, sigma_adjoin_m=0.0, sigma_adjoin_yaw_deg=0.0)
    init = tsai_init(net)
    photos = tuple(
        NetworkPhoto(
            name=ph.name,
            initial_camera=c,
            points_px=ph.points_px,
            points_world_m=net.nominal_world_points(j),
            focal_length_mm=6.0,
        )
        for j, (ph, c) in enumerate(zip(net.photos, init))
    )
    res = solve_network(NetworkProblem(photos=photos), NetworkOptions(sigma_px=SIGMA_PX))
    assert not res.placements and res.rms_px_total < 2 * SIGMA_PX
    err = np.linalg.norm(
        np.array([c.position_m for c in res.cameras]) - [c.position_m for c in net.true_cameras()], axis=1
    )
    assert np.all(err < 5 * np.linalg.norm(res.covariance.camera_centre_std_m, axis=1))


def test_bad_inputs_raise_input_errors():
    net = simulated_site(4, seed=13)
    init = tsai_init(net)
    with pytest.raises(InputError, match="anchor"):
        solve_network(net.problem(init, anchor_id="nope"))
    pls = list(net.placements_nominal)
    pls[3] = dataclasses.replace(pls[3], adjoins=("ghost",))
    prob = dataclasses.replace(net.problem(init), placements=tuple(pls))
    with pytest.raises(InputError, match="ghost"):
        solve_network(prob)
    with pytest.raises(InputError, match="sigma_px"):
        predict_network(net.problem(init, measured=False), 0.0)
    assert isinstance(init[0], TsaiCamera) and isinstance(pls[0], Placement)


def test_least_squares_engine_reaches_the_same_optimum():
    net = simulated_site(4, seed=14, sigma_px=SIGMA_PX)
    prob = net.problem(tsai_init(net))
    a = solve_network(prob, NetworkOptions(sigma_px=SIGMA_PX))
    b = solve_network(prob, NetworkOptions(sigma_px=SIGMA_PX, engine="least_squares"))
    assert np.isclose(a.cost, b.cost, rtol=1e-8)
    assert np.allclose(a.corrections_mm, b.corrections_mm, atol=1e-5)


def test_loop_closure_gap_is_reported():
    net = simulated_site(12, seed=15, sigma_px=SIGMA_PX, close_loop=True)
    res = solve_network(net.problem(tsai_init(net)), NetworkOptions(sigma_px=SIGMA_PX))
    (lc,) = res.loop_closures
    assert (lc.placement, lc.adjoins) == net.closing_pairs[0]
    assert lc.n_adjoinments == net.n_adjoinments_loop
    # the closure is consistent with the priors in this site: the gap is within its std
    assert np.hypot(*lc.gap_mm) < 4 * np.hypot(*lc.gap_std_mm)
    assert not any("loop closure" in w for w in res.warnings)


def test_full_camera_covariance_matches_centre_covariance():
    """camera_cov (tsai order, left rotation perturbation) propagates to the reported centre covariance."""
    from domino_grid.core.calib.network_solver import NetworkOptions, pnp_initial_camera, solve_network
    from domino_grid.core.geometry.transforms import rotvec_to_matrix
    from domino_grid.core.sim.synthetic.network import simulated_site

    net = simulated_site(6, seed=5)
    init = [
        pnp_initial_camera(
            net.nominal_world_points(j),
            ph.points_px,
            f_mm=ph.focal_length_mm,
            pixel_size_mm=ph.camera_true.pixel_size_mm,
            image_size_wh=ph.camera_true.image_size_wh,
        )
        for j, ph in enumerate(net.photos)
    ]
    res = solve_network(net.problem(init), NetworkOptions(sigma_px=net.sigma_px))
    cov = res.covariance
    for j, cam in enumerate(res.cameras):
        R, t = cam.R_cam_world, cam.t_cam_world_m
        eps = 1e-7
        A = np.zeros((3, cov.camera_cov.shape[1]))  # the pose's columns: the centre does not move with f or sx
        for k in range(6):
            d = np.zeros(6)
            d[k] = eps
            R2 = rotvec_to_matrix(d[:3]) @ R
            A[:, k] = (-R2.T @ (t + d[3:]) - (-R.T @ t)) / eps
        np.testing.assert_allclose(A @ cov.camera_cov[j] @ A.T, cov.camera_centre_cov_m2[j], rtol=1e-4, atol=1e-12)


def test_fitted_principal_point_prior_is_about_the_nominal_not_the_initial_estimate():
    """A single planar view fixes the principal point poorly: its prior must be centred on the
    survey's nominal value (image centre), not on the per-view Tsai estimate the solve starts from."""
    net = simulated_site(4, seed=8, shape="corridor")
    init = [
        c.replace(principal_point_px=(c.principal_point_px[0] + 25.0, c.principal_point_px[1] - 25.0))
        for c in tsai_init(net)
    ]
    prob = net.problem(init, fit_principal_point=True)
    nominal = [ph.camera_true.principal_point_px for ph in net.photos]
    photos = tuple(dataclasses.replace(ph, principal_point_prior_px=pp) for ph, pp in zip(prob.photos, nominal))
    tight = NetworkOptions(sigma_px=SIGMA_PX, sigma_principal_point_px=1e-3)
    res = solve_network(dataclasses.replace(prob, photos=photos), tight)
    for cam, pp in zip(res.cameras, nominal):
        np.testing.assert_allclose(cam.principal_point_px, pp, atol=0.01)
    # without a nominal the prior sits on the initial estimate (the old behaviour, kept for callers
    # that have no nominal value)
    res0 = solve_network(prob, tight)
    for cam, c0 in zip(res0.cameras, init):
        np.testing.assert_allclose(cam.principal_point_px, c0.principal_point_px, atol=0.01)


def test_leapfrog_chain_site_is_one_open_chain_of_about_five_placements_a_camera():
    from domino_grid.core.sim.synthetic import leapfrog_chain_site

    net = leapfrog_chain_site(30, seed=3, sigma_px=SIGMA_PX)
    pls = net.placements_nominal
    assert len(net.photos) == 30 and 4.5 * 30 < len(pls) < 6.5 * 30
    assert not net.closing_pairs
    # the adjoinments form one tree (an open chain with no loop): P - 1 edges, all connected
    ids = {p.id: i for i, p in enumerate(pls)}
    edges = [(ids[p.id], ids[a]) for p in pls for a in p.adjoins]
    assert len(edges) == len(pls) - 1
    parent = list(range(len(pls)))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in edges:
        ra, rb = root(a), root(b)
        assert ra != rb  # no cycle
        parent[ra] = rb
    # every dot of every photo lies on a dotted tile of its step, and the joint solve beats nominal
    res = solve_network(net.problem(tsai_init(net)))
    assert not res.faults
    nominal_err = np.array([np.subtract(n.corner_m, t.corner_m) for n, t in zip(pls, net.placements_true)])
    assert np.sqrt(np.mean(placement_errors_m(net, res) ** 2)) < np.sqrt(np.mean(nominal_err**2))


def test_a_solve_stopped_before_its_optimum_says_so_and_a_converged_one_is_at_it():
    net = simulated_site(12, seed=5, close_loop=True, sigma_px=SIGMA_PX)
    init = tsai_init(net)
    res = solve_network(net.problem(init))
    assert res.converged and res.decrement < NetworkOptions().decrement_tol
    assert not any("before converging" in w for w in res.warnings)
    # the optimum: one more Gauss-Newton solve from the answer moves nothing
    again = solve_network(net.problem(list(res.cameras)), NetworkOptions(detect_faults=False))
    assert np.max(np.abs(np.array([c.position_m for c in again.cameras]) - [c.position_m for c in res.cameras])) < 1e-6
    stopped = solve_network(net.problem(init), NetworkOptions(max_iterations=1))
    assert not stopped.converged and stopped.decrement > NetworkOptions().decrement_tol
    assert any("stopped before converging" in w for w in stopped.warnings)


def test_a_long_ring_converges_to_the_exact_optimum():
    """The bending modes of a long ring are far flatter than any LM damping floor: the solve must
    still reach the optimum (a decrement below tolerance), not stop where the damped steps crawl."""
    net = simulated_site(120, seed=2, close_loop=True, sigma_px=SIGMA_PX)
    res = solve_network(net.problem(tsai_init(net)), NetworkOptions(detect_faults=False, compute_covariance=False))
    assert res.converged and res.decrement < 1e-6


def test_knock_screen_clears_still_tiles_and_keeps_a_knock():
    """The local knock screen (the photos of one placement free, the rest held: a lower bound of
    the whole network's chi^2 drop) passes a real knock by far and clears a still tile far from
    it; the faults are the same as with every candidate re-solved whole."""
    from domino_grid.core.calib.network.lm import _solve_stage
    from domino_grid.core.calib.network_solver import _knock_screen

    net = simulated_site(10, seed=6, shape="corridor", advance=1, sigma_px=SIGMA_PX)
    shared = next(p for p in net.placements_nominal if p.steps == (4, 5))
    bad = inject_knocked_tile(net, shared.id, from_step=5, offset_m=(0.015, -0.01), yaw_deg=0.8, seed=1)
    prob = bad.problem(tsai_init(bad))
    o = NetworkOptions(sigma_px=SIGMA_PX)
    obs = build_observations(prob.photos, prob.placements, prob.target, require_points=True)
    anchors, _ = _gauge_anchors(prob, obs, list(prob.placements))
    model = _Model(prob, obs, list(prob.placements), o, SIGMA_PX, anchors)
    x, _ = _solve_stage(model, model.initial_x(), model.free_self, o.loss, o)
    pls = list(prob.placements)
    far = next(k for k, p in enumerate(pls) if p.steps == (0, 1) and p.kind == "dotted")
    knocked = [p.id for p in pls].index(shared.id)
    drop, step = _knock_screen(prob, model, x, obs, pls, knocked, [5], o)
    assert drop > o.knock_chi2 and step == 5
    drop, _ = _knock_screen(prob, model, x, obs, pls, far, [1], o)
    assert -1e-6 <= drop < o.knock_screen_fraction * o.knock_chi2
    with_screen = solve_network(prob, o)
    whole = solve_network(prob, dataclasses.replace(o, knock_screen_fraction=0.0))
    assert [f.message for f in with_screen.faults] == [f.message for f in whole.faults]
    assert any(f.kind == "placement" and f.placement == shared.id for f in with_screen.faults)
