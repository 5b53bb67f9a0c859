"""The joint solve's estimated sigma (core.calib.uncertainty.effective_sigma through
core.calib.network): the dots' residuals over their effective degrees of freedom, 2K - tr(H_d).

The ratio estimated / injected sigma is checked on seeded surveys from the one generator against
its chi-square spread (std of sigma_hat / sigma about 1 / sqrt(2 dof)), in the cases where the
estimate before (rows - parameters - chi^2 of the priors) read the noise low: every principal
point fitted with its 20 px prior against a 6.4 px truth, the lens prior 10 % against 2 %."""

import dataclasses

import numpy as np
import pytest

from domino_grid.core.calib.network.covariance import _factor, _prior_hat_rows, _prior_hat_trace
from domino_grid.core.calib.network.gauge import _gauge_anchors
from domino_grid.core.calib.network.model import _Model
from domino_grid.core.calib.network_solver import NetworkOptions, solve_network
from domino_grid.core.calib.observations import build_observations
from domino_grid.core.calib.uncertainty import effective_sigma, estimate_sigma
from domino_grid.core.errors import CalibrationError, InputError
from domino_grid.core.geometry.conventions import image_centre_px
from domino_grid.core.sim.synthetic import simulated_site

SIGMA_PX = 0.15


def _model(prob, options):
    obs = build_observations(prob.photos, prob.placements, prob.target)
    placements = list(prob.placements)
    anchors, _ = _gauge_anchors(prob, obs, placements)
    return _Model(prob, obs, placements, options, SIGMA_PX, anchors)


def test_effective_sigma_without_priors_is_ssr_over_m_minus_n():
    rng = np.random.default_rng(3)
    r = rng.normal(size=(50, 2))
    assert estimate_sigma(r, 7) == pytest.approx(np.sqrt(np.sum(r**2) / (100 - 7)), rel=1e-12)
    s, dof = effective_sigma(float(np.sum(r**2)), 100, 6.4)
    assert dof == pytest.approx(93.6) and s == pytest.approx(np.sqrt(np.sum(r**2) / 93.6))
    with pytest.raises(CalibrationError, match="100 residuals for 100.0 parameters"):
        effective_sigma(1.0, 100, 100.0)


@pytest.mark.parametrize("dense_limit", [None, 0])
def test_prior_hat_trace_matches_the_dense_normal_matrix(dense_limit):
    """tr(N^-1 J_p^T J_p) from the selected inverse (dense and banded paths) = the dense formula,
    with every kind of prior row: adjoinments, surveyed tiles, the lens and principal points."""
    net = simulated_site(10, seed=4, n_surveyed=2, close_loop=True, pp_std_px=6.4, sigma_px=SIGMA_PX)
    prob = net.problem(net.true_cameras(), fit_principal_point=True)
    m = _model(prob, NetworkOptions(sigma_px=SIGMA_PX))
    x = m.initial_x()
    fac = _factor(m, x, m.free_self) if dense_limit is None else _factor(m, x, m.free_self, dense_limit=0)
    J = fac.J.toarray()
    Jd, Jp = J[: 2 * m.K], J[2 * m.K :]
    Ninv = np.linalg.inv(J.T @ J)
    rows = _prior_hat_rows(m, fac)
    assert len(rows) == m.n_prior > 0
    np.testing.assert_allclose(rows, np.einsum("ri,ij,rj->r", Jp, Ninv, Jp), rtol=1e-7, atol=1e-10)
    t = _prior_hat_trace(m, fac)
    n_free = int(m.free_self.sum())
    assert n_free - t == pytest.approx(np.trace(Ninv @ Jd.T @ Jd), rel=1e-8)  # the dots' hat trace
    assert 0.0 < t < m.n_prior  # a prior row's share is in (0, 1)


def _draw(seed, fit_pp):
    net = simulated_site(12, seed=seed, pp_std_px=6.4, sigma_px=SIGMA_PX)
    cams = net.true_cameras()
    if fit_pp:  # started at the image centre, fitted with the 20 px prior
        cams = [c.replace(principal_point_px=image_centre_px(c.image_size_wh)) for c in cams]
    return net.problem(cams, fit_principal_point=fit_pp)


def test_estimated_sigma_is_unbiased_when_priors_are_wider_than_the_truth():
    """8 seeds x 12 cameras, every principal point fitted (prior 20 px, truth 6.4 px; lens prior 10 %,
    truth 2 %): the mean ratio within 3 standard errors of 1 (each seed's std 1/sqrt(2 dof), ~0.047
    at ~226 dof), where the estimate before reads ~9 % low (outside the same band)."""
    ratios, before, dofs = [], [], []
    for seed in range(1, 9):
        prob = _draw(seed, True)
        res = solve_network(prob)
        ratios.append(res.sigma_px / SIGMA_PX)
        dofs.append(res.dof_effective)
        before.append(solve_network(prob, NetworkOptions(sigma_estimator="prior_chi2")).sigma_px / SIGMA_PX)
    sem = float(np.mean(1.0 / np.sqrt(2.0 * np.array(dofs)))) / np.sqrt(len(ratios))
    assert abs(np.mean(ratios) - 1.0) < 3.0 * sem, (np.mean(ratios), sem)
    assert np.mean(before) < 1.0 - 3.0 * sem  # the test tells the two apart
    # the spread over seeds is the chi-square one (not a constant: the estimate follows the data)
    assert 0.3 * sem * np.sqrt(8) < np.std(ratios, ddof=1) < 2.5 * sem * np.sqrt(8)


def test_dof_effective_counts_the_parameters_the_dots_pay_for():
    prob = _draw(2, True)
    res = solve_network(prob)
    m = _model(prob, NetworkOptions())
    K2 = 2 * int(sum(res.n_points))
    n_free = int(m.free_self.sum())
    # a prior pins part of what it constrains: the dots pay for fewer than the free parameters
    assert K2 - n_free < res.dof_effective < K2 - n_free + m.n_prior
    # the covariance states the same sigma; a given sigma keeps it, the dof still reported
    assert res.covariance.sigma_px == res.sigma_px
    fixed = solve_network(prob, NetworkOptions(sigma_px=0.2))
    assert fixed.sigma_px == 0.2 and not fixed.sigma_estimated and fixed.dof_effective is not None


def test_sigma_estimator_option_is_checked():
    prob = _draw(1, False)
    with pytest.raises(InputError, match="sigma_estimator must be 'effective' or 'prior_chi2'"):
        solve_network(prob, dataclasses.replace(NetworkOptions(), sigma_estimator="rows"))
