"""The report's HTML: styles, number formatting, tables and the sections."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .figures import _correction_xy_mm
from .gather import _Accuracy, _Cam, _finite, _hex, _std_pos_m, _std_scalar, _Truth, _vec

# ----------------------------------------------------------------------------- HTML helpers
_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.2em auto;max-width:1100px;
     padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.15em;margin:.1em 0;color:#444;display:inline-block;margin-right:.6em} h1+p.note{display:inline} h2{margin-top:1.8em;border-bottom:1px solid #ddd;padding-bottom:.2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em;max-width:100%}
th,td{border:1px solid #ccc;padding:.25em .45em;vertical-align:top;overflow-wrap:anywhere}
th{background:#f3f3f3;text-align:left} td.n{text-align:right;font-variant-numeric:tabular-nums}
table.fit{width:100%;table-layout:fixed}
table.lights{width:100%} .lights th:nth-child(n+7){width:24%} .lights td:nth-child(-n+2){white-space:nowrap}
.scroll{max-width:100%;overflow-x:auto}
.ok{color:#00694f;font-weight:600} .failed{color:#a33b00;font-weight:600}
.sw{display:inline-block;width:.9em;height:.9em;border-radius:50%;vertical-align:-.1em;margin-right:.35em}
.note{color:#555;font-size:.92em}
figure{margin:1em 0;break-inside:avoid;page-break-inside:avoid}
figure img{max-width:100%;height:auto;border:1px solid #ddd;display:block}
figcaption{font-size:.85em;color:#444;max-width:100%}
.banner{border:3px solid #888;border-radius:8px;padding:.7em 1em;margin:.5em 0 1em}
.banner .word{font-size:2.2em;font-weight:800;letter-spacing:.04em;margin-right:.4em}
.banner.PASS{border-color:#009e73;background:#e8f6f1} .banner.PASS .word{color:#00694f}
.banner.CHECK{border-color:#e69f00;background:#fdf3e0} .banner.CHECK .word{color:#8a5d00}
.banner.FAIL{border-color:#d55e00;background:#fbeae0} .banner.FAIL .word{color:#a33b00}
.banner .big{font-size:1.25em;font-weight:600}
.banner ol,.banner ul{margin:.3em 0 .2em 1.2em;padding:0}
.light{display:inline-block;min-width:4.6em;padding:0 .35em;border-radius:.6em;font-weight:700;text-align:center}
.light.green{background:#d6f0e7;color:#00694f} .light.amber{background:#fbe6bf;color:#7a5200}
.light.red{background:#f6d3bf;color:#a33b00}
.summary td:first-child{font-weight:600;background:#fafafa;width:32%}
.toc{font-size:.9em;color:#555}
@media print{
  body{max-width:none;margin:0;padding:0;font-size:10pt}
  h2{break-after:avoid;page-break-after:avoid;margin-top:1.2em}
  table{font-size:8pt} th,td{padding:.15em .3em}
  .scroll{overflow:visible}
  table.wide{table-layout:fixed;width:100%}
  tr{break-inside:avoid;page-break-inside:avoid}
  a{color:inherit;text-decoration:none}
  .toc,.noprint{display:none}
  .banner{break-inside:avoid}
}
"""


def _figure(fig, alt: str, extra: str = "") -> str:
    """A <figure> with the image embedded as a data URI (the report is one self-contained file).

    The <img> carries what tests and checkers read: ``data-label-boxes`` (x0,y0,x1,y1 of every
    placed label, ``;``-separated, image px), ``data-legend`` (legend entry kinds) and ``data-marks``
    (kinds of mark drawn)."""
    if fig is None:
        return ""
    h, w = fig.image.shape[:2]
    boxes = ";".join(",".join(str(int(v)) for v in b) for _, b in fig.labels)
    meta = (
        f' data-label-boxes="{boxes}" data-legend="{_e(" ".join(fig.legend))}"'
        f' data-marks="{_e(" ".join(sorted(fig.marks)))}"'
    )
    return (
        f'<figure><img src="{fig.data_uri()}" alt="{_e(alt)}" width="{w}" height="{h}"{meta}>'
        f"<figcaption>{_e(fig.caption)}{extra}</figcaption></figure>"
    )


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _n(v, fmt: str = "{:.3f}", none: str = "&mdash;") -> str:
    if v is None or not _finite(v):
        return none
    return fmt.format(float(v))


def _fx(v: float, digits: int) -> str:
    """Fixed-point text without a negative zero ("0.000", not "-0.000")."""
    return f"{round(float(v), digits) + 0.0:.{digits}f}"


def _sg(v: float, digits: int) -> str:
    """Signed fixed-point text without a negative zero ("+0.0", not "-0.0")."""
    return f"{round(float(v), digits) + 0.0:+.{digits}f}"


def _pm(v, s, fmt: str = "{:.3f}", sfmt: str | None = None) -> str:
    if v is None or not _finite(v):
        return "&mdash;"
    out = fmt.format(float(v))
    if s is not None and _finite(s) and s > 0:
        out += " &plusmn; " + (sfmt or fmt).format(float(s))
    return out


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool] | None = None) -> str:
    numeric = numeric or [False] * len(header)
    h = "".join(f"<th>{c}</th>" for c in header)
    body = "".join(
        "<tr>"
        + "".join(f'<td class="n">{v}</td>' if numeric[k] else f"<td>{v}</td>" for k, v in enumerate(r))
        + "</tr>"
        for r in rows
    )
    if len(header) > 6:  # wide tables: scroll on a narrow screen, fixed layout on paper
        return f'<div class="scroll"><table class="wide"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table></div>'
    return f'<table class="fit"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def _value_text(v) -> str:
    if isinstance(v, bool) or v is None:
        return _e(v)
    if _finite(v):
        return _e(f"{float(v):.6g}")
    if isinstance(v, (list, tuple, np.ndarray)):
        a = list(np.asarray(v, dtype=object).ravel())[:12]
        return "[" + ", ".join(_value_text(x) for x in a) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_e(k)}: {_value_text(x)}" for k, x in list(v.items())[:12]) + "}"
    return _e(v)


def _loop_text(lc: Mapping) -> str:
    gap = _vec(lc.get("gap_mm"), 2)
    std = _vec(lc.get("gap_std_mm"), 2)
    out = f"{np.hypot(*gap):.1f} mm" if gap is not None else "&mdash;"
    if std is not None:
        out += f" (std {np.hypot(*std):.1f} mm)"
    if lc.get("n_adjoinments"):
        out += f" over {int(lc['n_adjoinments'])} adjoinments"
    if _finite(lc.get("per_adjoinment_mm")):
        out += f", {float(lc['per_adjoinment_mm']):.2f} mm per adjoinment"
    return out


def _summary_extras(extra: dict, placements) -> list[tuple[str, str]]:
    """Summary rows for the joint solve's and the demo's fields, in words; unknown fields as they are."""
    rows = []
    extra = dict(extra)
    wstd = extra.pop("world_std_rms_mm", None)
    if _finite(wstd):
        rows.append(("Predicted world error (joint covariance, at the dots)", f"{float(wstd):.1f} mm RMS"))
    sig = extra.pop("sigma_px", None)
    est = extra.pop("sigma_estimated", None)
    dof = extra.pop("dof_effective", None)
    if _finite(sig):
        how = " (given)" if est is not None else ""
        if est:
            how = " (estimated from the residuals" + (
                f", {float(dof):.0f} effective degrees of freedom)" if _finite(dof) else ")"
            )
        rows.append(("Dot localisation sigma", f"{float(sig):.3f} px" + how))
    faults = extra.pop("faults", None)
    if faults is not None:
        rows.append(
            (
                "Faults excluded",
                "none"
                if not faults
                else "<br>".join(_e(f.get("message", f)) if isinstance(f, Mapping) else _e(f) for f in faults),
            )
        )
    loops = extra.pop("loop_closures", None)
    if loops:
        worst = max(
            loops,
            key=lambda c: np.hypot(*(_vec(c.get("gap_mm"), 2) if _vec(c.get("gap_mm"), 2) is not None else (0.0, 0.0))),  # type: ignore[misc]  # not None: checked
        )
        rows.append(
            (
                "Loops of adjoinments",
                f"{len(loops)}; worst: {_e(worst.get('placement'))} against "
                f"{_e(worst.get('adjoins'))}, {_loop_text(worst)}",
            )
        )
    anchors = extra.pop("anchors", None)
    surveyed = [p.get("id") for p in placements if p.get("surveyed")]
    if surveyed:
        rows.append(
            (
                "World frame",
                f"the floor plan, through {len(surveyed)} surveyed tile(s): {_e(', '.join(map(str, surveyed)))}",
            )
        )
    elif anchors:
        rows.append(
            ("World frame", f"anchor tile {_e(', '.join(map(str, anchors)))} at its nominal pose (no surveyed tile)")
        )
    warnings = extra.pop("warnings", None)
    if warnings:
        rows.append(("Warnings", "<br>".join(_e(w) for w in warnings)))
    it = extra.pop("joint_iterations", None)
    if it is not None:
        rows.append(("Joint solve iterations", _value_text(it)))
    if extra.get("joint_error"):
        rows.append(("Joint solve", f'<span class="failed">{_e(extra.pop("joint_error"))}</span>'))
    truth = extra.pop("truth", None)
    if isinstance(truth, Mapping) and truth.get("n_ok"):
        line = []
        if _finite(truth.get("world_error_rms_mm")):
            line.append(
                f"world error {float(truth['world_error_rms_mm']):.1f} mm RMS against a predicted "
                f"{float(truth.get('world_std_rms_mm', np.nan)):.1f} mm "
                f"(ratio {float(truth.get('world_achieved_over_predicted', np.nan)):.2f})"
            )
        if _finite(truth.get("centre_error_rms_mm")):
            line.append(
                f"camera centres {float(truth['centre_error_rms_mm']):.1f} mm RMS against a predicted "
                f"{float(truth.get('centre_std_rms_mm', np.nan)):.1f} mm "
                f"(ratio {float(truth.get('achieved_over_predicted', np.nan)):.2f})"
            )
        rows.append(("Against the truth", "; ".join(line) + ' (<a href="#accuracy">details</a>)'))
    for k, v in extra.items():
        rows.append((_e(k), _value_text(v)))
    return rows


# ----------------------------------------------------------------------------- sections
def _section_solver(result: dict, cams: Sequence[_Cam], acc: Sequence[_Accuracy], placements, network) -> str:
    s = result.get("summary") or {}
    n_ok = sum(c.status == "ok" for c in cams)
    n_fail = len(cams) - n_ok
    rows = [
        (
            "Cameras calibrated",
            f'<span class="ok">{n_ok}</span> of {len(cams)}'
            + (f' (<a href="#failures" class="failed">{n_fail} failed</a>)' if n_fail else ""),
        )
    ]
    rms = s.get("rms_px")
    if not _finite(rms):
        allres = [c.residuals_px for c in cams if c.residuals_px is not None and len(c.residuals_px)]
        rms = float(np.sqrt(np.mean(np.sum(np.vstack(allres) ** 2, axis=1)))) if allres else None
    rows.append(
        (
            "Reprojection error (RMS over all dots)",
            f"{_n(rms)} px"
            if rms is not None
            else "&mdash; (no camera solved)"
            if not n_ok
            else "&mdash; (not in the result)",
        )
    )
    rows.append(("Solver", _e(s.get("solver", "per-camera"))))
    rows.append(("Run time", f"{_n(s.get('time_s'), '{:.2f}')} s"))
    if acc:
        we = np.concatenate([a.world_err_mm for a in acc]) if acc else np.zeros(0)
        ce = [float(np.linalg.norm(a.centre_err_m)) * 1000 for a in acc if a.centre_err_m is not None]
        if we.size:
            rows.append(
                (
                    "World error (true dots back-projected through the estimated cameras)",
                    f"mean {we.mean():.2f} mm, max {we.max():.2f} mm over {we.size} points",
                )
            )
        if ce:
            rows.append(
                (
                    "Camera centre error",
                    f"median {np.median(ce):.1f} mm, max {max(ce):.1f} mm ({len(ce)} cameras with ground truth)",
                )
            )
    corr = [np.hypot(*c) for c in (_correction_xy_mm(p) for p in placements) if c is not None]
    if placements:
        rows.append(
            (
                "Tile placements solved",
                f"{len(placements)}" + (f", largest correction {max(corr):.1f} mm" if corr else ""),
            )
        )
    lc = (network or {}).get("loop_closure")
    if lc is not None:
        rows.append(
            (
                "Loop closure (worst loop)",
                _loop_text(lc)
                if isinstance(lc, Mapping) and "gap_mm" in lc
                else _value_text(lc) + (" mm" if _finite(lc) else ""),
            )
        )
    known = {"cameras_ok", "cameras_failed", "rms_px", "time_s", "solver"}
    # said at the top of the report (the verdict banner, the camera table, the check tiles)
    known |= {"verdict", "tolerance_mm", "tolerance_source", "verdict_reasons", "actions", "camera_lights"}
    known |= {"check_error_rms_mm", "check_measurement_rms_mm", "check_tiles"}
    extra = {k: v for k, v in s.items() if k not in known}
    extra.update(dict((network or {}).get("summary") or {}))
    rows += _summary_extras(extra, placements)
    body = "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in rows)
    return (
        '<h2 id="summary">Solver details</h2><table class="summary fit">' + body + "</table>"
        '<p class="note">The <b>reprojection error</b> is the distance in the photo between where a dot was found '
        "and where the calibrated camera says it should be; with good photos it is a few tenths of a pixel. The "
        "&plusmn; values are one standard deviation of each estimate, from the dot measurement noise propagated "
        "through the solve.</p>"
    )


def _section_cameras(cams: Sequence[_Cam]) -> str:
    rows = []
    for c in cams:
        e = c.entry
        std = e.get("std") or {}
        status = f'<span class="{"ok" if c.status == "ok" else "failed"}">{_e(c.status)}</span>'
        name = f'<span class="sw" style="background:{_hex(c.colour_bgr)}"></span>{_e(c.name)}'
        if c.camera is None:
            rows.append([name, status] + ["&mdash;"] * 8 + [_e(c.error or "")])
            continue
        cam = c.camera
        pp_std = _vec(std.get("principal_point_px"), 2)
        pp = f"{cam.principal_point_px[0]:.1f}, {cam.principal_point_px[1]:.1f}" + (
            f" &plusmn; {pp_std[0]:.1f}, {pp_std[1]:.1f}" if pp_std is not None else " (fixed)"
        )
        pos = cam.position_m
        ps = _std_pos_m(std)
        pos_s = ", ".join(_fx(v, 3) for v in pos)
        ps_s = ", ".join(f"{v * 1000:.1f}" for v in ps) if ps is not None else "&mdash;"
        note = _e(e.get("grid_ordering") or "")
        rows.append(
            [
                name,
                status,
                _pm(cam.f_mm, _std_scalar(std, "f_mm"), "{:.4f}")
                + (f"<br>sx {_pm(cam.sx, _std_scalar(std, 'sx'), '{:.5f}')}" if cam.sx != 1.0 else ""),
                _pm(cam.kappa1_per_mm2, _std_scalar(std, "kappa1_per_mm2"), "{:.3e}", "{:.1e}"),
                pp,
                pos_s,
                ps_s,
                _n(e.get("rms_px")),
                _n(e.get("max_px")),
                _n(e.get("n_points"), "{:.0f}"),
                note,
            ]
        )
    table = _table(
        [
            "Camera",
            "Status",
            "f (mm)",
            "&kappa;<sub>1</sub> (mm<sup>-2</sup>)",
            "Principal point (px)",
            "Centre x, y, z (m)",
            "&plusmn; std x, y, z (mm)",
            "RMS (px)",
            "Max (px)",
            "Dots",
            "Grid order / note",
        ],
        rows,
        [False, False, True, True, True, True, True, True, True, True, False],
    )
    return (
        '<h2 id="cameras">Camera parameters</h2><p class="note">In survey order. f is the focal length; &kappa;<sub>1</sub> is Tsai\'s radial '
        "distortion (positive = barrel); the principal point is where the optical axis meets the photo, in "
        "pixels from the centre of the top-left pixel; the centre is the camera's position in the world "
        "(metres, floor z = 0). RMS and Max are the reprojection errors of the camera's dots.</p>" + table
    )


def _section_failures(cams: Sequence[_Cam]) -> str:
    failed = [c for c in cams if c.status != "ok"]
    if not failed:
        body = "<p>Nothing failed: every camera of the survey was calibrated.</p>"
    else:
        items = "".join(f"<li><b>{_e(c.name)}</b>: {_e(c.error or 'no reason was recorded')}</li>" for c in failed)
        body = (
            "<p>These cameras have no calibration. Each sentence says what went wrong and what to change "
            f"(photo, grid size, survey fields); fix it and run the calibration again.</p><ul>{items}</ul>"
        )
    return f'<h2 id="failures">What failed and why</h2>{body}'


def _section_residuals(cams: Sequence[_Cam], figs: Mapping, hist, mag: float | None, note: str = "") -> str:
    head = (
        '<h2 id="residuals">Residuals in the photos</h2><p class="note">Each circle is a dot where it was found '
        "in the photo; the arrow is its residual (found minus predicted by the calibrated camera), magnified"
        + (f" <b>x{mag:g} for every camera</b>" if mag else "")
        + "; a cross marks a dot the joint solve excluded as a fault. Arrows of random lengths and directions "
        "mean measurement noise only. Arrows that turn together across the photo (all outwards, all one way) "
        "mean the model does not fit: a wrong distortion, a tile that moved, a dot matched to the wrong world "
        "point. Cameras are in the order of the camera table (worst first).</p>"
    )
    if not figs:
        why = (
            "no camera was calibrated"
            if not any(c.camera is not None for c in cams)
            else "the dot positions are not in the result file; pass the pipeline run to draw them"
        )
        return head + f"<p>No residual figure: {why}.</p>"
    items = "".join(_figure(fig, f"residuals of {name}") for name, fig in figs.items())
    return head + _figure(hist, "residual histogram") + items + (f'<p class="note">{note}</p>' if note else "")


def _section_floor(fig, cams: Sequence[_Cam]) -> str:
    head = '<h2 id="floor-map">Floor map</h2>'
    if fig is None:
        return head + "<p>Nothing to draw: no camera was calibrated and no site was given.</p>"
    no_dots = any(c.camera is not None for c in cams) and not any(c.points_px is not None for c in cams)
    extra = " (Dots are not drawn: pass the pipeline run to the report.)" if no_dots else ""
    return head + _figure(fig, "floor map", _e(extra))


def _section_placements(placements: Sequence[dict], fig, network) -> str:
    head = '<h2 id="placements">Tile placements</h2>'
    if not placements:
        return head + (
            "<p>This result has no jointly solved tile placements (each camera was solved on its own "
            "from the survey's nominal dot positions).</p>"
        )
    rows = []
    for p in placements:
        corner = _vec(p.get("corner_m"), 2)
        corr = p.get("correction_mm")
        cv = _vec(corr, 2)
        corr_s = (
            f"{_sg(cv[0], 2)}, {_sg(cv[1], 2)} ({np.hypot(*cv):.2f})"
            if cv is not None
            else _n(corr, "{:.2f}")
            if _finite(corr)
            else "&mdash;"
        )
        std_mm = p.get("std_mm")
        if std_mm is None and p.get("std_m") is not None:
            std_mm = np.asarray(p["std_m"], dtype=float) * 1000.0
        sv = np.asarray(std_mm, dtype=float).ravel() if std_mm is not None else np.zeros(0)
        std_s = ", ".join(f"{v:.2f}" for v in sv) if sv.size and np.all(np.isfinite(sv)) else "&mdash;"
        role = (
            " (check tile)"
            if p.get("check_only")
            else " (surveyed)"
            if p.get("surveyed")
            else " (anchor)"
            if p.get("anchor")
            else ""
        )
        rows.append(
            [
                _e(p.get("id")),
                _e(p.get("kind", "") + role),
                f"{corner[0]:.4f}, {corner[1]:.4f}" if corner is not None else "&mdash;",
                _pm(p.get("yaw_deg"), p.get("std_yaw_deg"), "{:.3f}"),
                corr_s,
                _n(p.get("correction_yaw_deg"), "{:+.3f}"),
                std_s,
            ]
        )
    table = _table(
        [
            "Placement",
            "Kind",
            "Corner x, y (m)",
            "Yaw (deg)",
            "Correction dx, dy (|d|) (mm)",
            "Yaw correction (deg)",
            "Std (mm)",
        ],
        rows,
        [False, False, True, True, True, True, True],
    )
    text = (
        '<p class="note">The joint solve moves every tile placement from where the survey says it lies '
        "(nominal) to where the photos say it lies; the correction is solved minus nominal, in world axes. "
        "A <b>surveyed</b> tile's nominal pose was measured on site and ties the network to the floor plan; "
        "without any, the <b>anchor</b> tile defines the world frame.</p>"
    )
    lc = (network or {}).get("loop_closure")
    if lc is not None:
        lc_s = (
            _loop_text(lc)
            if isinstance(lc, Mapping) and "gap_mm" in lc
            else _value_text(lc) + (" mm" if _finite(lc) else "")
        )
        text += (
            f"<p><b>Loop closure</b>: {lc_s}. The placements are laid "
            "one against the other around the loop; this is how far the chain is off when it comes back to "
            "its start.</p>"
        )
    return head + text + _figure(fig, "placement corrections") + table


def _section_accuracy(
    cams: Sequence[_Cam], acc: Sequence[_Accuracy], predicted: dict, truth: _Truth, placements: Sequence[dict]
) -> str:
    head = '<h2 id="accuracy">Predicted vs achieved accuracy</h2>'
    ok = [c for c in cams if c.camera is not None]
    parts = []
    if acc:
        src = "the plan's prediction" if predicted else "the calibration's own a-posteriori std"
        rows, z = [], []
        entries = {c.name: c.entry for c in cams}
        w_sq, w_std_sq, w_n = 0.0, 0.0, 0
        for a in acc:
            e = a.centre_err_m * 1000.0
            s = a.pos_std_m * 1000.0 if a.pos_std_m is not None else None
            ratio = None
            if s is not None and np.all(s > 0):
                ratio = float(np.linalg.norm(e) / np.linalg.norm(s))
                z.extend((e / s).tolist())
            we = a.world_err_mm
            w_pred = (entries.get(a.name) or {}).get("world_std_mm")
            if we.size and _finite(w_pred):
                w_sq += float(np.sum(we**2))
                w_std_sq += float(w_pred) ** 2 * we.size
                w_n += we.size
            rows.append(
                [
                    _e(a.name),
                    ", ".join(_sg(v, 1) for v in e),
                    f"{np.linalg.norm(e):.1f}",
                    ", ".join(f"{v:.1f}" for v in s) if s is not None else "&mdash;",
                    _n(ratio, "{:.2f}"),
                    _pm(a.f_err_mm, None, "{:+.4f}") + (f" (std {a.f_std_mm:.4f})" if a.f_std_mm else ""),
                    _pm(a.k_err, None, "{:+.2e}") + (f" (std {a.k_std:.1e})" if a.k_std else ""),
                    f"{we.mean():.2f}" if we.size else "&mdash;",
                    f"{we.max():.2f}" if we.size else "&mdash;",
                    f"{np.sqrt(np.mean(we**2)):.2f}" if we.size else "&mdash;",
                    _n(w_pred, "{:.2f}"),
                    f"{we.size} ({_e(a.world_source)})" if we.size else "&mdash;",
                ]
            )
        table = _table(
            [
                "Camera",
                "Centre error dx, dy, dz (mm)",
                "|error| (mm)",
                "Predicted std x, y, z (mm)",
                "|error| / |std|",
                "f error (mm)",
                "&kappa;<sub>1</sub> error",
                "World error mean (mm)",
                "World error max (mm)",
                "World error RMS (mm)",
                "Predicted world error RMS (mm)",
                "Points",
            ],
            rows,
            [False] + [True] * 11,
        )
        if w_n:
            ratio_w = np.sqrt(w_sq / w_n) / np.sqrt(w_std_sq / w_n)
            table += (
                f"<p><b>World error over all dots</b>: {np.sqrt(w_sq / w_n):.2f} mm RMS against a predicted "
                f"{np.sqrt(w_std_sq / w_n):.2f} mm (ratio {ratio_w:.2f}; the prediction is the joint solve's "
                "covariance propagated to the floor at each camera's dots). One survey is one draw: the "
                "ratio scatters around 1, the more so the fewer tiles were surveyed (on the sample site it "
                "stays within 25 % in 11 of 12 simulated surveys with 6 survey tiles, 9 of 12 with 4).</p>"
            )
        zs = (
            (
                f"<p><b>RMS of the normalised centre errors</b> (error / predicted std, per axis, over "
                f"{len(z)} values): {float(np.sqrt(np.mean(np.square(z)))):.2f}. It is about 1 when the predicted "
                "uncertainty is right, clearly above 1 (say 2) when the prediction is optimistic and below 1 when it "
                "is pessimistic; with few cameras it scatters.</p>"
            )
            if z
            else ""
        )
        parts.append(
            f'<p class="note">Ground truth was given. Predicted std: {src}. The <b>world error</b> is what a '
            "user of the cameras sees: the true dot positions are projected into each photo with the true "
            "camera, back-projected onto the floor with the estimated camera and compared with the true "
            "positions.</p>" + table + zs
        )
        pl_rows = []
        for p in placements:
            t = truth.placements.get(str(p.get("id")))
            est = _vec(p.get("corner_m"), 2)
            if t is None or est is None:
                continue
            d = (est - t[0]) * 1000.0
            pl_rows.append(
                [
                    _e(p["id"]),
                    f"{_sg(d[0], 2)}, {_sg(d[1], 2)}",
                    f"{np.hypot(*d):.2f}",
                    _n(float(p.get("yaw_deg") or 0.0) - t[1], "{:+.3f}"),
                ]
            )
        if pl_rows:
            parts.append(
                "<p>Placements against the true placements:</p>"
                + _table(
                    ["Placement", "Corner error dx, dy (mm)", "|error| (mm)", "Yaw error (deg)"],
                    pl_rows,
                    [False, True, True, True],
                )
            )
    elif predicted and ok:
        rows = []
        for c in ok:
            p = predicted.get(c.name)
            if p is None:
                continue
            sp, sa = _std_pos_m(p), _std_pos_m(c.entry.get("std"))
            ratio = (
                float(np.linalg.norm(sa) / np.linalg.norm(sp))
                if sp is not None and sa is not None and np.any(sp)
                else None
            )
            rows.append(
                [
                    _e(c.name),
                    ", ".join(f"{v * 1000:.1f}" for v in sp) if sp is not None else "&mdash;",
                    ", ".join(f"{v * 1000:.1f}" for v in sa) if sa is not None else "&mdash;",
                    _n(ratio, "{:.2f}"),
                    _n(_std_scalar(p, "f_mm"), "{:.4f}"),
                    _n(_std_scalar(c.entry.get("std"), "f_mm"), "{:.4f}"),
                ]
            )
        parts.append(
            '<p class="note">No ground truth was given: the plan\'s predicted standard deviations are '
            "compared with those the calibration achieved (a-posteriori, from its residuals).</p>"
            + _table(
                [
                    "Camera",
                    "Predicted centre std x, y, z (mm)",
                    "Achieved centre std (mm)",
                    "Achieved / predicted",
                    "Predicted f std (mm)",
                    "Achieved f std (mm)",
                ],
                rows,
                [False, True, True, True, True, True],
            )
        )
    else:
        parts.append(
            "<p>No ground truth and no prediction were given, so there is nothing to compare. (The demo and "
            "the benchmarks pass the true cameras; the <code>predict</code> command gives the prediction.) "
            "The &plusmn; values in the camera table are the achieved a-posteriori uncertainties.</p>"
        )
    return head + "".join(parts)


def _section_conventions() -> str:
    return (
        '<h2 id="conventions">Conventions</h2><ul class="note">'
        "<li>World: metres, right-handed, the floor is z = 0, +Z up (Blender's frame).</li>"
        "<li>Camera frame: OpenCV's (x right, y down, z forward); a world point p is p_cam = R p + t.</li>"
        "<li>Pixels: (u, v) with u right and v down; (0, 0) is the centre of the top-left pixel.</li>"
        "<li>Lens: Tsai's model, focal length and pixel size in mm, &kappa;<sub>1</sub> in mm<sup>-2</sup> on "
        "the sensor: X<sub>u</sub> = X<sub>d</sub> (1 + &kappa;<sub>1</sub> r<sub>d</sub><sup>2</sup>).</li>"
        "<li>Standard deviations are 1 sigma. Residuals are observed minus predicted.</li>"
        "<li>This report is one file: mail it as it is. To print or make a PDF: the browser's File &gt; Print "
        "(A4 or Letter; Save as PDF).</li></ul>"
    )
