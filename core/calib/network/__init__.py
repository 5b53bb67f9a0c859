"""The joint network solver, split along its seams; the public entry is :mod:`core.calib.network_solver`.

============== ===================================================================================
``data``       the public inputs, options and results (NetworkPhoto, NetworkProblem, ...)
``model``      the parameter layout, residuals, priors and analytic sparse Jacobian (what to optimise)
``lm``         the solvers: sparse Levenberg-Marquardt, scipy least_squares, robust losses (how to solve)
``covariance`` the sparse a-posteriori covariance (Pedersini Eq. A.5) and loop-closure misclosures
``gauge``      the gauge (anchor placements) and the graph of adjoinments
``faults``     outlier dots, wrong photos, knocked tiles
``noise``      the localisation sigma and per-photo noise
============== ===================================================================================
"""
