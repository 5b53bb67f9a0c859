"""The joint solve's stated stds with the principal point held: the consider covariance
(core.calib.network.consider; docs/benchmarks/consider.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from domino_grid.core.calib.network.consider import held_columns
from domino_grid.core.calib.network.covariance import _covariance
from domino_grid.core.calib.network.gauge import _gauge_anchors
from domino_grid.core.calib.network.lm import _colmap
from domino_grid.core.calib.network.model import _GROUP_SIZE, _PL_SIZE, _POSE_SIZE, _SX, _Model
from domino_grid.core.calib.network_solver import NetworkOptions, solve_network
from domino_grid.core.calib.observations import build_observations
from domino_grid.core.calib.tsai import SX_PRIOR_STD
from domino_grid.core.errors import InputError
from domino_grid.core.geometry.conventions import image_centre_px
from domino_grid.core.io.survey import parse_survey, survey_to_dict
from domino_grid.core.sim.synthetic import simulated_site

PP_STD_PX = 6.4  # the default held std at 640 px wide: 1 % of the width


def _held_site(seed: int, n_cameras: int = 8):
    """A loop site whose true principal points are off the centre by N(0, 6.4 px) per axis and whose
    pixel aspects are off 1 by N(0, 0.002) (the held stds' defaults); the photos' initial cameras are
    the true ones with the principal point at the centre and square pixels (held there)."""
    net = simulated_site(n_cameras, seed=seed, pp_std_px=PP_STD_PX, sx_std=SX_PRIOR_STD)
    init = [c.replace(principal_point_px=image_centre_px(c.image_size_wh), sx=1.0) for c in net.true_cameras()]
    return net, net.problem(init)


def test_held_principal_point_centre_errors_fall_inside_their_stated_covariance_at_the_chi2_rate():
    """Over 30 draws x 8 cameras the 3-D centre errors' Mahalanobis distance against the stated
    covariance is chi^2 with 3 degrees of freedom: the fraction inside its 68.3 % and 95 % regions
    is within 3 binomial stds (n = the cameras) of them. Without the held share (the covariance as
    before) the same errors fall outside: the test can fail."""
    d2, d2_before = [], []
    for seed in range(30):
        net, prob = _held_site(seed)
        res = solve_network(prob, NetworkOptions(detect_faults=False))
        cov = res.covariance
        assert cov is not None and cov.camera_centre_cov_held_m2 is not None
        for j, ph in enumerate(net.photos):
            e = res.cameras[j].position_m - ph.camera_true.position_m
            C = cov.camera_centre_cov_m2[j]
            C0 = C - cov.camera_centre_cov_held_m2[j]
            d2.append(float(e @ np.linalg.solve(C, e)))
            d2_before.append(float(e @ np.linalg.solve(C0, e)))
    d2, d2_before = np.array(d2), np.array(d2_before)
    n = len(d2)
    for p in (0.683, 0.95):
        q = chi2.ppf(p, 3)
        tol = 3.0 * np.sqrt(p * (1 - p) / n)
        assert abs(np.mean(d2 <= q) - p) <= tol, (p, np.mean(d2 <= q), tol)
    p = 0.683
    assert np.mean(d2_before <= chi2.ppf(p, 3)) < p - 3.0 * np.sqrt(p * (1 - p) / n)


def _model(prob, options):
    obs = build_observations(prob.photos, prob.placements, prob.target, require_points=True)
    anchors, _ = _gauge_anchors(prob, obs, list(prob.placements))
    return _Model(prob, obs, list(prob.placements), options, 0.15, anchors)


@pytest.mark.parametrize("dense_limit", [1500, 0])
def test_consider_covariance_matches_the_dense_formula(dense_limit):
    """C = N^-1 + S P S^T with S = N^-1 J_x^T J_c (and the held block P, the cross terms -S P) from
    dense matrices, against the sparse blocks, dense and banded reduced solve; one camera fits its
    principal point (nothing to consider there but its held sx)."""
    net, prob = _held_site(3)
    photos = list(prob.photos)
    photos[0] = dataclasses.replace(photos[0], fit_principal_point=True)
    photos[1] = dataclasses.replace(photos[1], principal_point_std_px=2.0)  # its own std
    prob = dataclasses.replace(prob, photos=tuple(photos))
    m = _model(prob, NetworkOptions(sigma_px=0.15))
    x = m.initial_x()
    cov, _, _ = _covariance(m, x, m.free_self, dense_limit=dense_limit)
    free = m.free_self
    held = held_columns(m, free)
    pp = held.intr_idx != _SX
    assert sorted(set(held.group[pp].tolist())) == list(range(1, m.G))  # all but the fitted camera
    assert held.var[pp & (held.group == 1)] == pytest.approx(4.0)
    assert held.var[pp & (held.group == 2)] == pytest.approx(PP_STD_PX**2)
    # every camera holds its pixel aspect (one view each): sx = 1 +- 0.002, as a photo solved alone
    assert sorted(held.group[~pp].tolist()) == list(range(m.G)) and held.var[~pp] == pytest.approx(SX_PRIOR_STD**2)
    J = m.jacobian(x, _colmap(free)).toarray()
    cmc = np.full(m.n_full, -1)
    cmc[held.full_idx] = np.arange(held.full_idx.size)
    Jc = m.jacobian(x, cmc).toarray()
    Ni = np.linalg.inv(J.T @ J)
    S = Ni @ J.T @ Jc
    nf, nh = Ni.shape[0], held.var.size
    F = np.zeros((nf + nh, nf + nh))
    F[:nf, :nf] = Ni + S @ np.diag(held.var) @ S.T
    F[:nf, nf:] = -S * held.var
    F[nf:, :nf] = F[:nf, nf:].T
    F[nf:, nf:] = np.diag(held.var)
    at = np.full(m.n_full, -1)
    at[free] = np.arange(nf)
    at[held.full_idx] = nf + np.arange(nh)
    for j in range(m.M):
        g, p = m.photo_group[j], m.photo_pose[j]
        ii = at[g * _GROUP_SIZE : (g + 1) * _GROUP_SIZE]
        ok = ii >= 0
        ref = np.zeros((_GROUP_SIZE, _GROUP_SIZE))
        ref[np.ix_(ok, ok)] = F[np.ix_(ii[ok], ii[ok])]
        np.testing.assert_allclose(cov.intrinsics_cov[j], ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
        pi = at[m.off_p + _POSE_SIZE * p + np.arange(_POSE_SIZE)]
        refp = F[np.ix_(pi, pi)]
        np.testing.assert_allclose(cov.pose_cov[j], refp, rtol=1e-6, atol=1e-9 * np.abs(refp).max())
        if ok[2]:  # a held or fitted principal point: its cross terms with the pose
            cross = F[np.ix_(pi, ii[2:4])]
            got = cov.camera_cov[j][:_POSE_SIZE, _POSE_SIZE + 2 : _POSE_SIZE + 4]
            assert np.abs(got).max() > 0
            # camera_cov's rotation is the left perturbation: compare the translation rows
            np.testing.assert_allclose(got[3:], cross[3:], rtol=1e-6, atol=1e-9 * np.abs(cross).max())
    for i in range(m.P):
        li = at[m.off_l + _PL_SIZE * i + np.arange(3)]
        if (li >= 0).all():
            refl = F[np.ix_(li, li)]
            np.testing.assert_allclose(cov.placement_cov[i], refl, rtol=1e-6, atol=1e-9 * np.abs(refl).max())
    # the held share alone (the fitted camera's own point is not held: only the others' reach it)
    plain, _, _ = _covariance(_model(prob, NetworkOptions(sigma_px=0.15, consider_held=False)), x, free)
    np.testing.assert_allclose(
        cov.camera_centre_cov_m2 - plain.camera_centre_cov_m2, cov.camera_centre_cov_held_m2, atol=1e-12
    )
    assert cov.held_principal_point_std_px[0] == 0
    assert cov.held_principal_point_std_px[1] == pytest.approx(2.0)
    assert np.all(np.diagonal(cov.camera_centre_cov_held_m2[1:], axis1=1, axis2=2) > 0)


def test_principal_point_std_px_in_the_survey_scales_the_held_share():
    """A photo's principal_point_std_px (survey field) is its held point's std: the held share of the
    centre covariance scales with its square; 0 considers nothing; negative is refused (the held sx
    not considered here, ``held_sx_std`` 0, so that the share is the principal point's alone)."""
    net, prob = _held_site(5, n_cameras=4)
    o = NetworkOptions(sigma_px=0.15, held_sx_std=0.0)
    shares = []
    for s in (0.0, 1.0, 3.0):
        photos = tuple(dataclasses.replace(p, principal_point_std_px=s) for p in prob.photos)
        m = _model(dataclasses.replace(prob, photos=photos), o)
        cov, _, _ = _covariance(m, m.initial_x(), m.free_self)
        shares.append(cov.camera_centre_cov_held_m2)
    assert np.all(shares[0] == 0)
    np.testing.assert_allclose(shares[2], 9.0 * shares[1], rtol=1e-9, atol=1e-15)
    d = net.survey_dict()
    d["cameras"][0]["principal_point_std_px"] = 1.5
    survey = parse_survey(d, check_files=False)
    assert survey.photos[0].principal_point_std_px == 1.5 and survey.photos[1].principal_point_std_px is None
    assert survey_to_dict(survey)["cameras"][0]["principal_point_std_px"] == 1.5
    d["cameras"][0]["principal_point_std_px"] = -1.0
    with pytest.raises(InputError, match="principal_point_std_px"):
        parse_survey(d, check_files=False)


def test_the_result_std_names_the_held_principal_point_and_its_share():
    """Through the pipeline (per-camera Tsai, then the joint solve): a held camera's ``std`` has
    ``principal_point_held_px`` (its assumed std: the survey's ``principal_point_std_px``, else 1 % of
    the width) and ``position_held_m`` (its centre's held share, at most the whole std), not
    ``principal_point_px``; its (12, 12) covariance carries the held point's variance; a fitted
    camera has its fitted ``principal_point_px`` std, and a held share from its held sx only
    (``sx_held``, 0.002: every camera here sees one view)."""
    from domino_grid.core.calib.joint import solve_joint
    from domino_grid.core.geometry.camera_model import CAMERA_PARAM_NAMES
    from domino_grid.core.pipeline import PipelineOptions, calibrate_photo

    net = simulated_site(6, seed=7, pp_std_px=PP_STD_PX, close_loop=True, sigma_px=0.15)
    d = net.survey_dict()
    d["cameras"][0]["fit_principal_point"] = True
    d["cameras"][1]["principal_point_std_px"] = 2.0
    survey = parse_survey(d, check_files=False)
    opts = PipelineOptions(sigma_px=0.15)
    outcomes = [calibrate_photo(c, survey, opts) for c in survey.photos]
    joint, result, err = solve_joint(survey, outcomes, opts)
    assert err is None and result is not None
    cx = CAMERA_PARAM_NAMES.index("cx_px")
    fitted, own, default = joint[0].std, joint[1].std, joint[2].std
    assert "principal_point_px" in fitted and "principal_point_held_px" not in fitted
    assert all(joint[j].std["sx_held"] == SX_PRIOR_STD and "sx" not in joint[j].std for j in range(len(joint)))
    assert np.all(np.array(fitted["position_held_m"]) > 0)  # its held sx, and the others' held points
    assert own["principal_point_held_px"] == [2.0, 2.0] and default["principal_point_held_px"] == [6.4, 6.4]
    for j in range(1, len(joint)):
        s = joint[j].std
        assert "principal_point_px" not in s
        assert np.all(np.array(s["position_held_m"]) > 0)
        assert np.all(np.array(s["position_held_m"]) <= np.array(s["position_m"]) + 1e-12)
    assert joint[1].camera_cov[cx, cx] == pytest.approx(4.0)
    assert joint[2].camera_cov[cx, cx] == pytest.approx(PP_STD_PX**2)
