"""The verdict of a calibration: PASS / CHECK / FAIL against a stated floor tolerance, a traffic
light per camera with what to redo, and what changed since the previous run.

What a site engineer needs first (docs/file_format.md, ``summary.verdict``):

- **Tolerance** T (mm, an RMS length of the floor error): ``calibrate --tolerance-mm``, else
  ``TOLERANCE_FACTOR`` (1.5) x the plan's predicted world error (the survey's top-level
  ``predicted_world_error_mm``, which ``plan`` writes), else ``DEFAULT_TOLERANCE_MM`` (5 mm).
- **Floor accuracy**: the joint solve's predicted world error at the dots (``world_std_rms_mm``:
  its covariance, scaled by the noise the photos actually show, propagated to the floor).
- **Check tiles** (``placements[i].check_only``): surveyed tiles held out of the solve; their
  measured pose against the solved one is the independent figure (surveyors' check points). The
  tape's own error adds in quadrature: with the floor just within T, a check tile's error has an
  RMS length of sqrt(T^2 + M^2) = B, M the RMS length of the measurement error. T is an RMS over
  the floor, so one tile's error beyond B is no proof: a 2-D error of RMS length B exceeds B in
  37 % of draws (and, tape aside, a floor as good as the plan's prediction T / 1.5 in 11 %). So the check
  tiles' RMS error C over n tiles is tested: ``2 n C^2 / B^2`` is chi-square with 2n degrees of
  freedom for a floor at T (each tile's error one isotropic 2-D draw), and C beyond the
  ``CHECK_TILE_CONFIDENCE`` (95 %) quantile, B sqrt(chi2_0.95(2n) / 2n) (1.73 B for one tile,
  1.39 B for four), shows the floor worse than T: FAIL. C between B and that is CHECK (more check
  tiles, or re-measure them, tell).
- **FAIL**: a camera has no calibration (failed, or its photo was excluded), the floor accuracy
  is worse than T, or the check tiles show it worse than T (above). **CHECK**: usable, but
  some camera or tile is out of line (amber) and says what to look at, the check tiles are above
  B without proving the floor worse, or the joint solve stopped
  before converging (``summary.joint_converged`` false). **PASS**: otherwise.
  The exit code never depends on the verdict.

A camera is flagged (amber) when, compared with the others or with the plan:

- its residuals are larger than the network's dot noise explains (a chi-square test of its
  residual components at p < 0.001, an RMS per axis at least 1.3x the network's sigma and above
  the 0.1 px that plans assume), or the joint solve
  excluded some of its dots;
- the floor error in its view (``world_std_mm``) exceeds T, while the network as a whole is
  within T or the camera is 1.5x worse than the others' median (else the verdict already fails);
- its centre is poorly determined: centre std above 3x the median of the others (and 10 mm);
- it sits far from its planned position: more than max(5x the median distance of the others,
  0.15 m) from ``position_hint_m``;
- with ground truth (demo, benchmarks): its world error is above 1.5x its predicted one and
  above T, or its centre error is beyond the 99 % chi-square bound of its std.

A surveyed tile is flagged when the photos put it further from its measured pose than the
measurement sigma allows (normalised by the residual's std sqrt(sigma^2 - std^2), chi-square
with 2 degrees of freedom above 13.8, p < 0.001), a tile the solver found knocked, and a check
tile beyond 3x its expected error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ..pipeline import PipelineRun

#: Tolerance without --tolerance-mm and without a plan prediction, mm (RMS floor error).
DEFAULT_TOLERANCE_MM = 5.0
#: Default tolerance as a multiple of the plan's predicted world error.
TOLERANCE_FACTOR = 1.5
#: Confidence at which check tiles must show the floor worse than the tolerance to FAIL it (one-sided):
#: a floor at the tolerance FAILs on its check tiles in 5 % of surveys, one as good as its plan in ~0.1 %.
CHECK_TILE_CONFIDENCE = 0.95
#: A camera's residual RMS over the network sigma below which it is never flagged.
RESIDUAL_RATIO_MIN = 1.3
#: ... and the RMS below which it is never flagged, px: the dot noise plans assume
#: (core.plan.prediction.DEFAULT_SIGMA_PX); residuals within it cost no floor accuracy the plan promised.
RESIDUAL_MIN_PX = 0.1
#: p-value of the per-camera residual chi-square test below which a camera is flagged.
RESIDUAL_P = 1e-3
#: Centre std above this multiple of the other cameras' median (and CENTRE_STD_MIN_MM) is flagged.
CENTRE_STD_FACTOR = 3.0
CENTRE_STD_MIN_MM = 10.0
#: Distance from the planned position above max(this x the others' median, PLAN_DISTANCE_MIN_M).
PLAN_DISTANCE_FACTOR = 5.0
PLAN_DISTANCE_MIN_M = 0.15
#: chi-square bounds used: 2 dof at p = 0.001 (tile priors), 3 dof at p = 0.01 (centre vs truth).
CHI2_2DOF_P001 = 13.816
CHI2_3DOF_P01 = 11.345

VERDICTS = ("PASS", "CHECK", "FAIL")
LIGHTS = ("green", "amber", "red")


@dataclass(frozen=True)
class Tolerance:
    """The floor tolerance the verdict is decided against.

    Attributes:
        value_mm: RMS length of the floor error allowed, mm.
        source: where it comes from, in words.
    """

    value_mm: float
    source: str


def tolerance_for(
    tolerance_mm: float | None, plan_joint_dot_std_rms_mm: float | None, given_by: str = "--tolerance-mm"
) -> Tolerance:
    """The tolerance: given (by ``given_by``, in words: the flag or the panel's option), else 1.5x the
    plan's prediction, else 5 mm (see the module docstring).

    Raises:
        ValueError: a given tolerance that is not a positive finite number.
    """
    if tolerance_mm is not None:
        if not (isinstance(tolerance_mm, (int, float)) and math.isfinite(tolerance_mm) and tolerance_mm > 0):
            raise ValueError(f"the tolerance must be a positive number of mm, got {tolerance_mm!r}")
        return Tolerance(float(tolerance_mm), given_by)
    p = plan_joint_dot_std_rms_mm
    if isinstance(p, (int, float)) and not isinstance(p, bool) and math.isfinite(p) and p > 0:
        return Tolerance(
            TOLERANCE_FACTOR * float(p), f"{TOLERANCE_FACTOR:g} x the plan's predicted world error {float(p):.1f} mm"
        )
    return Tolerance(DEFAULT_TOLERANCE_MM, f"default {DEFAULT_TOLERANCE_MM:g} mm (the survey has no plan prediction)")


@dataclass(frozen=True)
class Flag:
    """One finding about a camera or a tile.

    Attributes:
        light: "amber" (look at it) or "red" (no usable calibration: redo).
        what: the finding, with its figures.
        action: what to do, starting with a verb and naming the camera or tile.
    """

    light: str
    what: str
    action: str


@dataclass(frozen=True)
class CameraVerdict:
    """A camera's traffic light: its worst flag's light, or green."""

    name: str
    light: str
    flags: tuple[Flag, ...]
    joint_dot_std_mm: float | None
    rms_px: float | None
    centre_std_mm: float | None
    plan_distance_m: float | None


@dataclass(frozen=True)
class Verdict:
    """PASS / CHECK / FAIL and everything behind it.

    Attributes:
        word: "PASS", "CHECK" or "FAIL".
        tolerance: the tolerance used.
        joint_dot_std_rms_mm: the floor accuracy (predicted world error RMS at the dots), or None.
        check_error_mm: RMS error at the check tiles, or None without check tiles.
        check_bound_mm: sqrt(T^2 + M^2), the check error's RMS for a floor just within T (above it:
            CHECK), or None.
        check_fail_mm: the check error beyond which the check tiles show the floor worse than T at
            ``CHECK_TILE_CONFIDENCE`` (FAIL), or None.
        reasons: why the word is not PASS (sentences), empty for PASS.
        actions: what to redo, most important first.
        cameras: every camera, worst first (red, amber, green; then by floor error).
        tiles: (placement id, flag) findings on tiles.
    """

    word: str
    tolerance: Tolerance
    joint_dot_std_rms_mm: float | None
    check_error_mm: float | None
    check_bound_mm: float | None
    reasons: tuple[str, ...]
    actions: tuple[str, ...]
    cameras: tuple[CameraVerdict, ...]
    tiles: tuple[tuple[str, Flag], ...]
    check_fail_mm: float | None = None

    def headline(self) -> str:
        """One line: the word, the floor accuracy against the tolerance, the first reason."""
        parts = [self.word]
        if self.joint_dot_std_rms_mm is not None:
            parts.append(
                f"floor accuracy {self.joint_dot_std_rms_mm:.1f} mm RMS (tolerance {self.tolerance.value_mm:.1f} mm)"
            )
        else:
            parts.append(f"floor accuracy unknown (tolerance {self.tolerance.value_mm:.1f} mm)")
        if self.check_error_mm is not None:
            parts.append(f"check tiles {self.check_error_mm:.1f} mm RMS")
        s = parts[0] + ": " + ", ".join(parts[1:])
        if self.reasons:
            s += f"; {self.reasons[0]}"
        return s

    def to_summary(self) -> dict:
        """The result summary's fields: ``verdict``, ``tolerance_mm``, ``tolerance_source``,
        ``verdict_reasons``, ``actions``, ``camera_lights`` ({name: light})."""
        return {
            "verdict": self.word,
            "tolerance_mm": round(self.tolerance.value_mm, 3),
            "tolerance_source": self.tolerance.source,
            "verdict_reasons": list(self.reasons),
            "actions": list(self.actions),
            "camera_lights": {c.name: c.light for c in self.cameras},
        }


def _num(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _norm3(v) -> float | None:
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    return float(np.linalg.norm(a)) if a.size == 3 and np.all(np.isfinite(a)) else None


def check_fail_factor(n_tiles: int, confidence: float | None = None) -> float:
    """How far above sqrt(T^2 + M^2) the check tiles' RMS error must be to show, at ``confidence``
    (default ``CHECK_TILE_CONFIDENCE``), a floor worse than T: sqrt(chi2_q(2n) / 2n) for ``n_tiles``
    tiles (1.73 for one, 1.39 for four, -> 1 for many)."""
    from scipy.special import gammaincinv  # chi2.ppf(q, k) = 2 P^-1(k / 2, q); scipy.stats takes 2 s to import

    q = CHECK_TILE_CONFIDENCE if confidence is None else confidence
    dof = 2 * max(1, int(n_tiles))
    return math.sqrt(2.0 * float(gammaincinv(dof / 2.0, q)) / dof)


def _chi2_sf(x: float, dof: int) -> float:
    from scipy.special import gammaincc  # chi2.sf(x, k) = Q(k / 2, x / 2); scipy.stats takes 2 s to import

    return float(gammaincc(dof / 2.0, x / 2.0))


def _median_of_others(values: Mapping[str, float | None], name: str) -> float | None:
    others = [v for k, v in values.items() if k != name and v is not None]
    return float(np.median(others)) if others else None


def decide(
    result: Mapping,
    tolerance: Tolerance,
    *,
    planned_positions_m: Mapping[str, Sequence[float]] | None = None,
    truth_errors: Mapping[str, Mapping] | None = None,
) -> Verdict:
    """Decide the verdict of a result (see the module docstring for every rule).

    Args:
        result: the result dict (``domino-result/1``), with its summary (``world_std_rms_mm``,
            ``sigma_px``, ``faults``, ``check_*`` fields when present).
        tolerance: from :func:`tolerance_for`.
        planned_positions_m: {camera name: planned centre (3,) world m} (the survey's
            ``position_hint_m``), optional.
        truth_errors: {camera name: {"world_rms_mm", "world_std_mm", "centre_err_mm" (3,),
            "centre_std_mm" (3,)}} against ground truth, optional (demo, benchmarks).
    """
    T = tolerance.value_mm
    summary = dict(result.get("summary") or {})
    cams = [c for c in result.get("cameras") or [] if isinstance(c, Mapping)]
    sigma = _num(summary.get("sigma_px"))
    faults = [f for f in summary.get("faults") or [] if isinstance(f, Mapping)]
    dot_faults: dict[str, list] = {}
    for f in faults:
        if f.get("kind") == "dot" and f.get("photo"):
            dot_faults.setdefault(str(f["photo"]), []).append(f)
    ok = [c for c in cams if c.get("status") == "ok"]
    centre_std = {str(c.get("name")): _norm3((c.get("std") or {}).get("position_m")) for c in ok}
    centre_std = {k: (v * 1000.0 if v is not None else None) for k, v in centre_std.items()}
    plan_dist: dict[str, float | None] = {}
    for c in ok:
        name = str(c.get("name"))
        hint = (planned_positions_m or {}).get(name)
        pos = c.get("position_m")
        plan_dist[name] = (
            _norm3(np.subtract(np.asarray(pos, float), np.asarray(hint, float)))
            if hint is not None and pos is not None
            else None
        )
    floor_all = _num(summary.get("world_std_rms_mm"))
    wstds = {str(c.get("name")): _num(c.get("world_std_mm")) for c in ok}
    cam_verdicts = []
    for c in cams:
        name = str(c.get("name"))
        flags: list[Flag] = []
        wstd = _num(c.get("world_std_mm"))
        med_w = _median_of_others(wstds, name)
        # each dot at its own std (a doubtful dot kept at its larger std), when the photo states them
        rms = _num(c.get("rms_px"))
        rms_test = _num(c.get("rms_weighted_px", c.get("rms_px")))
        if c.get("status") != "ok":
            err = str(c.get("error") or "no reason was recorded")
            flags.append(Flag("red", f"not calibrated: {err}", f"re-shoot or fix {name}, then re-run: {err}"))
        else:
            n = int(c.get("n_points") or 0)
            if rms_test is not None and sigma and n >= 4:
                # rms_px is the RMS residual LENGTH; sigma is per axis: sum of the 2n squared
                # components / sigma^2 = n rms^2 / sigma^2 ~ chi^2 with 2n - 6 dof (its pose)
                per_axis = rms_test / math.sqrt(2.0)
                ratio = per_axis / sigma
                p = _chi2_sf(n * rms_test**2 / sigma**2, max(2 * n - 6, 1))
                if ratio >= RESIDUAL_RATIO_MIN and per_axis > RESIDUAL_MIN_PX and p < RESIDUAL_P:
                    flags.append(
                        Flag(
                            "amber",
                            f"residuals {per_axis:.3f} px per axis, {ratio:.1f}x the network's dot noise "
                            f"{sigma:.3f} px",
                            f"re-shoot {name}: sharper photo (focus, motion), or check its tiles did not move",
                        )
                    )
            bad = dot_faults.get(name, [])
            if bad:
                rcs = ", ".join(
                    f"({f['rc'][0]},{f['rc'][1]})" for f in bad[:6] if isinstance(f.get("rc"), (list, tuple))
                )
                flags.append(
                    Flag(
                        "amber",
                        f"{len(bad)} dot(s) excluded as off" + (f": {rcs}" if rcs else ""),
                        f"re-shoot {name}: {len(bad)} dot{'s' if len(bad) > 1 else ''} off (occluded or a stray blob?)",
                    )
                )
            if wstd is not None and wstd > T and (floor_all is None or floor_all <= T or wstd > 1.5 * (med_w or 0.0)):
                flags.append(
                    Flag(
                        "amber",
                        f"floor error in its view {wstd:.1f} mm RMS > tolerance {T:.1f} mm",
                        f"{name}: add a survey tile in its view (or a larger grid)",
                    )
                )
            cs = centre_std.get(name)
            med = _median_of_others(centre_std, name)
            if cs is not None and med is not None and cs > max(CENTRE_STD_FACTOR * med, CENTRE_STD_MIN_MM):
                flags.append(
                    Flag(
                        "amber",
                        f"centre poorly determined: std {cs:.0f} mm against a median {med:.0f} mm for the others",
                        f"{name}: depth poorly determined, add a survey tile in its view or a grid spread wider",
                    )
                )
            d = plan_dist.get(name)
            medd = _median_of_others(plan_dist, name)
            if d is not None and d > max(PLAN_DISTANCE_FACTOR * (medd or 0.0), PLAN_DISTANCE_MIN_M):
                flags.append(
                    Flag(
                        "amber",
                        f"{d:.2f} m from its planned position"
                        + (f" (the others: median {medd:.2f} m)" if medd is not None else ""),
                        f"{name}: check the photo is {name}'s and the camera is where it should be mounted",
                    )
                )
            t = (truth_errors or {}).get(name)
            if t:
                wr, ws = _num(t.get("world_rms_mm")), _num(t.get("world_std_mm"))
                if wr is not None and ws and wr > 1.5 * ws and wr > T:
                    flags.append(
                        Flag(
                            "amber",
                            f"world error against the truth {wr:.1f} mm, {wr / ws:.1f}x its predicted {ws:.1f} mm",
                            f"{name}: re-shoot and re-check its tiles (the truth says it is worse than predicted)",
                        )
                    )
                e, s = t.get("centre_err_mm"), t.get("centre_std_mm")
                if e is not None and s is not None:
                    e, s = np.asarray(e, float), np.asarray(s, float)
                    if e.size == 3 and s.size == 3 and np.all(s > 0):
                        d2 = float(np.sum((e / s) ** 2))
                        if d2 > CHI2_3DOF_P01:
                            flags.append(
                                Flag(
                                    "amber",
                                    f"centre {np.linalg.norm(e):.0f} mm from the truth, {math.sqrt(d2):.1f} of its std",
                                    f"{name}: its std is optimistic; re-shoot with more tilt or more dots",
                                )
                            )
        light = "red" if any(f.light == "red" for f in flags) else "amber" if flags else "green"
        cam_verdicts.append(
            CameraVerdict(name, light, tuple(flags), wstd, rms, centre_std.get(name), plan_dist.get(name))
        )
    order = {"red": 0, "amber": 1, "green": 2}
    cam_verdicts.sort(key=lambda v: (order[v.light], -(v.joint_dot_std_mm or 0.0), v.name))

    # tiles
    tiles: list[tuple[str, Flag]] = []
    for p in result.get("placements") or []:
        if not isinstance(p, Mapping) or not p.get("surveyed") or p.get("check_only"):
            continue
        corr = p.get("correction_mm")
        sig = _num(p.get("sigma_m"))
        sig_mm = (sig if sig is not None else 0.002) * 1000.0
        std = p.get("std_xy_m") or ([p["std_m"]] * 2 if _num(p.get("std_m")) else None)
        if corr is None or std is None:
            continue
        c = np.asarray(corr, float).ravel()
        s = np.asarray(std, float).ravel() * 1000.0
        if c.size != 2 or s.size != 2:
            continue
        resid_std = np.sqrt(np.maximum(sig_mm**2 - s**2, (0.3 * sig_mm) ** 2))
        d2 = float(np.sum((c / resid_std) ** 2))
        if d2 > CHI2_2DOF_P001:
            pid = str(p.get("id"))
            tiles.append(
                (
                    pid,
                    Flag(
                        "amber",
                        f"surveyed tile {pid}: the photos put it {np.hypot(*c):.1f} mm from where it was measured "
                        f"(measured to {sig_mm:.0f} mm)",
                        f"re-measure {pid}",
                    ),
                )
            )
    for f in faults:
        if f.get("kind") == "placement" and f.get("placement"):
            pid = str(f["placement"])
            tiles.append(
                (
                    pid,
                    Flag(
                        "amber",
                        f"tile {pid} moved between photos (knocked?): solved as two placements",
                        f"check tile {pid}: if it was knocked, re-shoot the cameras of the later steps",
                    ),
                )
            )
    checks = [t for t in summary.get("check_tiles") or [] if isinstance(t, Mapping)]
    for t in checks:
        e, x = _num(t.get("error_rms_mm")), _num(t.get("expected_rms_mm"))
        if e is not None and x and e > 3.0 * x:
            pid = str(t.get("id"))
            tiles.append(
                (
                    pid,
                    Flag(
                        "amber",
                        f"check tile {pid}: {e:.1f} mm from where it was measured, {e / x:.1f}x the {x:.1f} mm expected",
                        f"re-measure check tile {pid}; if it holds, add a survey tile near it",
                    ),
                )
            )

    floor = _num(summary.get("world_std_rms_mm"))
    check = _num(summary.get("check_error_rms_mm"))
    meas = _num(summary.get("check_measurement_rms_mm")) or 0.0
    bound = math.sqrt(T**2 + meas**2) if check is not None else None
    n_checks = max(1, len(checks))
    fail_at = bound * check_fail_factor(n_checks) if bound is not None else None
    fail, look = [], []
    n_red = sum(v.light == "red" for v in cam_verdicts)
    if not ok:
        fail.append("no camera was calibrated")
    elif n_red:
        fail.append(f"{n_red} of {len(cams)} camera(s) have no calibration")
    if floor is not None and floor > T:
        fail.append(f"floor accuracy {floor:.1f} mm RMS is worse than the tolerance {T:.1f} mm")
    if check is not None and bound is not None and fail_at is not None and check > bound:
        tiles_said = (
            f"{n_checks} check tiles are {check:.1f} mm RMS off their measured poses"
            if n_checks > 1
            else f"check tile is {check:.1f} mm RMS off its measured pose"
        )
        if check > fail_at:
            fail.append(
                f"the {tiles_said}, beyond {fail_at:.1f} mm: the floor is worse than the "
                f"tolerance {T:.1f} mm ({CHECK_TILE_CONFIDENCE:.0%} confidence, with the tape's {meas:.1f} mm)"
            )
        else:
            look.append(
                f"the {tiles_said}, above the {bound:.1f} mm a floor within the tolerance "
                f"{T:.1f} mm gives (with the tape's {meas:.1f} mm) but within what {'one tile' if n_checks == 1 else f'{n_checks} tiles'} can tell "
                f"({fail_at:.1f} mm): re-measure the check tiles or add more"
            )
    # a joint solve without a floor figure had no dots on the floor (a sheet on a hand-held board):
    # there is no floor to judge, the cameras' own flags stand
    no_floor = summary.get("solver") == "joint" and not summary.get("joint_error")
    if floor is None and ok and not no_floor:
        why = summary.get("joint_error") or "no joint solve (the survey has no placements or --per-camera)"
        look.append(f"the floor accuracy is unknown: {why}")
    if summary.get("joint_converged") is False:
        look.append("the joint solve stopped before converging: its cameras and floor accuracy are not the optimum's")
    n_amber = sum(v.light == "amber" for v in cam_verdicts)
    if n_amber:
        look.append(f"{n_amber} camera(s) out of line")
    if tiles:
        look.append(f"{len(tiles)} tile finding(s)")
    word = "FAIL" if fail else "CHECK" if look else "PASS"
    actions = [f.action for v in cam_verdicts for f in v.flags if f.light == "red"]
    actions += [f.action for _, f in tiles]
    actions += [f.action for v in cam_verdicts for f in v.flags if f.light == "amber"]
    if floor is not None and floor > T and not any("survey tile" in a for a in actions):
        actions.append("survey more tiles (plan --survey-tiles N) and re-run")
    seen, uniq = set(), []
    for a in actions:
        if a not in seen:
            seen.add(a)
            uniq.append(a)
    return Verdict(
        word,
        tolerance,
        floor,
        check,
        bound,
        tuple(fail + look),
        tuple(uniq),
        tuple(cam_verdicts),
        tuple(tiles),
        check_fail_mm=fail_at,
    )


def verdict_for_run(
    run_: PipelineRun,
    tolerance_mm: float | None = None,
    *,
    truth_errors: Mapping[str, Mapping] | None = None,
    tolerance_given_by: str = "--tolerance-mm",
) -> Verdict:
    """:func:`decide` for a :class:`core.pipeline.PipelineRun`: the tolerance from ``tolerance_mm``
    (given by ``tolerance_given_by``) or the survey's ``predicted_world_error_mm``, the planned
    positions from its ``position_hint_m``."""
    survey = run_.survey
    extra = dict(getattr(survey, "extra", None) or {})
    tol = tolerance_for(tolerance_mm, _num(extra.get("predicted_world_error_mm")), tolerance_given_by)
    planned = {c.name: c.position_hint_m for c in survey.photos if c.position_hint_m is not None}
    return decide(run_.result, tol, planned_positions_m=planned, truth_errors=truth_errors)


# ----------------------------------------------------------------------------- previous run
@dataclass(frozen=True)
class Change:
    """What changed for one camera since the previous result in the output folder."""

    name: str
    what: str


def compare_with_previous(result: Mapping, previous: Mapping) -> tuple[list[str], list[Change]]:
    """(overall sentences, per-camera changes) between ``previous`` and ``result`` (both result dicts).

    A camera is listed when its status changed, its centre moved by more than 3x its std (and
    1 mm), its RMS changed by more than 30 %, or its floor error changed by more than 20 %.
    """
    s0, s1 = previous.get("summary") or {}, result.get("summary") or {}
    overall = []
    v0, v1 = s0.get("verdict"), s1.get("verdict")
    if v0 or v1:
        overall.append(f"verdict {v0 or 'not recorded'} -> {v1 or 'not recorded'}")
    for key, label, unit in (
        ("world_std_rms_mm", "floor accuracy", "mm"),
        ("check_error_rms_mm", "check tiles", "mm"),
        ("rms_px", "reprojection RMS", "px"),
    ):
        a, b = _num(s0.get(key)), _num(s1.get(key))
        if a is not None or b is not None:
            fa = f"{a:.2f}" if a is not None else "none"
            fb = f"{b:.2f}" if b is not None else "none"
            overall.append(f"{label} {fa} -> {fb} {unit}")
    a, b = s0.get("cameras_ok"), s1.get("cameras_ok")
    if a is not None and b is not None:
        overall.append(f"cameras calibrated {a} -> {b}")
    before = {str(c.get("name")): c for c in previous.get("cameras") or [] if isinstance(c, Mapping)}
    changes = []
    for c in result.get("cameras") or []:
        if not isinstance(c, Mapping):
            continue
        name = str(c.get("name"))
        p = before.get(name)
        if p is None:
            changes.append(Change(name, "new in this run"))
            continue
        if p.get("status") != c.get("status"):
            changes.append(Change(name, f"{p.get('status')} -> {c.get('status')}"))
            continue
        if c.get("status") != "ok":
            continue
        parts = []
        try:
            d = np.asarray(c["position_m"], float) - np.asarray(p["position_m"], float)
            s = np.asarray((c.get("std") or {}).get("position_m") or [0, 0, 0], float)
            dn = float(np.linalg.norm(d)) * 1000.0
            sn = float(np.linalg.norm(s)) * 1000.0
            if dn > max(3.0 * sn, 1.0):
                parts.append(
                    f"centre moved {dn:.0f} mm ({dn / sn:.1f}x its std)" if sn else f"centre moved {dn:.0f} mm"
                )
        except (KeyError, TypeError, ValueError):
            pass
        for key, label, fmt, rel in (
            ("rms_px", "RMS", "{:.3f} px", 0.3),
            ("world_std_mm", "floor error", "{:.1f} mm", 0.2),
        ):
            a, b = _num(p.get(key)), _num(c.get(key))
            if a and b is not None and abs(b - a) > rel * a:
                parts.append(f"{label} {fmt.format(a)} -> {fmt.format(b)}")
        if parts:
            changes.append(Change(name, "; ".join(parts)))
    gone = sorted(set(before) - {str(c.get("name")) for c in result.get("cameras") or [] if isinstance(c, Mapping)})
    for name in gone:
        changes.append(Change(name, "not in this run"))
    return overall, changes
