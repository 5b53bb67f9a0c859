"""The report's first screen: the verdict banner, what to redo, the per-camera traffic lights
(worst first), the check tiles and what changed since the previous run."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from .gather import _Cam, _finite, _hex
from .html import _e, _n, _table
from .verdict import Change, Verdict


def section_verdict(verdict: Verdict, result: Mapping, cams: Sequence[_Cam]) -> str:
    """The banner: the word, the floor accuracy against the tolerance, the check tiles, the top actions."""
    s = result.get("summary") or {}
    T = verdict.tolerance
    n_ok = sum(c.status == "ok" for c in cams)
    floor = (
        f"Floor accuracy <b>{verdict.joint_dot_std_rms_mm:.1f} mm RMS</b> (predicted by the joint solve at the dots, "
        f"1 sigma) against a tolerance of <b>{T.value_mm:.1f} mm</b> ({_e(T.source)})."
        if verdict.joint_dot_std_rms_mm is not None
        else f"Floor accuracy <b>unknown</b>; tolerance {T.value_mm:.1f} mm ({_e(T.source)})."
    )
    check = ""
    if verdict.check_error_mm is not None:
        n = len(s.get("check_tiles") or [])
        meas = s.get("check_measurement_rms_mm")
        check = (
            f"<br>Independent check: <b>{verdict.check_error_mm:.1f} mm RMS</b> at {n} check tile(s) held out of the "
            f"solve (of which the tape's own error is about {float(meas):.1f} mm; a floor within the tolerance gives "
            f"{verdict.check_bound_mm:.1f} mm, and beyond {verdict.check_fail_mm:.1f} mm the check shows it worse)."
            if _finite(meas) and verdict.check_bound_mm is not None and verdict.check_fail_mm is not None
            else ""
        )
    else:
        check = (
            '<br><span class="note">No check tile: mark a surveyed tile <code>"check_only": true</code> in the survey '
            "to get an independent figure.</span>"
        )
    reasons = "".join(f"<li>{_e(r)}</li>" for r in verdict.reasons)
    acts = "".join(f"<li>{_e(a)}</li>" for a in verdict.actions[:8])
    more = (
        f'<p class="note">{len(verdict.actions) - 8} more in the <a href="#lights">camera table</a>.</p>'
        if len(verdict.actions) > 8
        else ""
    )
    cams_s = f"{n_ok} of {len(cams)} cameras calibrated ({_e(s.get('solver', 'per-camera'))} solve)."
    return (
        f'<div class="banner {verdict.word}" id="verdict"><span class="word">{verdict.word}</span> '
        f'<span class="big">{cams_s}</span><p>{floor}{check}</p>'
        + (f"<p><b>Why {verdict.word}:</b></p><ul>{reasons}</ul>" if reasons else "")
        + (f"<p><b>To do:</b></p><ol>{acts}</ol>{more}" if acts else "<p><b>Nothing to redo.</b></p>")
        + "</div>"
    )


def section_changes(overall: Sequence[str], changes: Sequence[Change]) -> str:
    items = "".join(f"<li>{_e(x)}</li>" for x in overall)
    rows = [[_e(c.name), _e(c.what)] for c in changes]
    table = _table(["Camera", "What changed"], rows) if rows else "<p>No camera changed beyond its uncertainty.</p>"
    return (
        '<h2 id="changes">Since the previous run</h2><p class="note">Compared with the result.json that was in '
        f"the output folder before this run.</p><ul>{items}</ul>{table}"
    )


def section_lights(verdict: Verdict, cams: Sequence[_Cam]) -> str:
    """The per-camera traffic-light table, worst first."""
    by_name = {c.name: c for c in cams}
    rows = []
    for v in verdict.cameras:
        c = by_name.get(v.name)
        sw = f'<span class="sw" style="background:{_hex(c.colour_bgr)}"></span>' if c is not None else ""
        what = "<br>".join(_e(f.what) for f in v.flags) or "&mdash;"
        todo = "<br>".join(_e(f.action) for f in v.flags) or "&mdash;"
        rows.append(
            [
                f'<span class="light {v.light}">{_e(v.light)}</span>',
                sw + _e(v.name),
                _n(v.joint_dot_std_mm, "{:.1f}"),
                _n(v.rms_px, "{:.3f}"),
                _n(v.centre_std_mm, "{:.0f}"),
                _n(v.plan_distance_m, "{:.2f}"),
                what,
                todo,
            ]
        )
    table = _table(
        [
            "Light",
            "Camera",
            "Floor error (mm)",
            "RMS (px)",
            "Centre std (mm)",
            "From plan (m)",
            "Finding",
            "To do",
        ],
        rows,
        [False, False, True, True, True, True, False, False],
    ).replace('class="wide"', 'class="wide lights"', 1)
    return (
        '<h2 id="lights">Cameras, worst first</h2><p class="note">Sorted worst first: red (no usable calibration), '
        "amber (usable, out of line with the others or the plan), green; then by the floor error in the camera's "
        "view (the predicted RMS std of its dots on the floor, mm). Centre std: the length of the camera centre's "
        "1-sigma std (mm); from plan: distance from its planned position (m).</p>" + table
    )


def section_checks(verdict: Verdict, result: Mapping) -> str:
    """Check tiles and tile findings (empty when there are neither)."""
    s = result.get("summary") or {}
    checks = [t for t in s.get("check_tiles") or [] if isinstance(t, Mapping)]
    parts = []
    if checks:
        rows = [
            [
                _e(t.get("id")),
                _n(t.get("error_rms_mm"), "{:.1f}"),
                f"{_n(t.get('dx_mm'), '{:+.1f}')}, {_n(t.get('dy_mm'), '{:+.1f}')}",
                _n(t.get("dyaw_deg"), "{:+.3f}"),
                _n(t.get("expected_rms_mm"), "{:.1f}"),
                _n(t.get("measurement_rms_mm"), "{:.1f}"),
            ]
            for t in checks
        ]
        parts.append(
            '<p class="note">A check tile is a surveyed tile held out of the solve (surveyors\' check points): the '
            "solve never saw its measured pose, so the difference between where the photos put it and where it was "
            "measured is an independent estimate of the floor error there (it includes the tape's error).</p>"
            + _table(
                [
                    "Check tile",
                    "Error RMS at its corners (mm)",
                    "Corner error dx, dy (mm)",
                    "Yaw error (deg)",
                    "Expected RMS (mm)",
                    "Tape's share (mm)",
                ],
                rows,
                [False, True, True, True, True, True],
            )
        )
    if verdict.tiles:
        parts.append(
            "<ul>" + "".join(f"<li>{_e(f.what)}: <b>{_e(f.action)}</b></li>" for _, f in verdict.tiles) + "</ul>"
        )
    if not parts:
        return ""
    return '<h2 id="checks">Check tiles and tile findings</h2>' + "".join(parts)
