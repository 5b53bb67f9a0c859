"""Benchmark: Pedersini's multi-view modes on real photographs, beside OpenCV and BoofCV.

The photos of tests/data/real_photos (BoofCV's example data, CC BY 4.0; README.md there), no
position hints, no pixel size (pixel units), their surveys in the same folders:

- ``sony``: 14 photos of one hand-held compact (one ``camera_id``, a static sheet);
- ``sony-boards``: the same photos as a fixed camera and 14 hand-held board poses (must give the
  same intrinsics);
- ``bumblebee``: the Bumblebee2 pairs 01-06 as a fixed left/right rig (``fixed_pose``) with a
  ``board_pose`` per pair.

Side by side, per set: photos found, fx and fy (px; ours fits the pixel aspect sx = fx / fy, the
survey's ``fit_sx`` by default, and a row gives ours with it held at 1), principal point (px), the radial terms (ours as
OpenCV's best-fit k1 k2, ``opencv_dist``; Tsai's own kappa are in the distorted radius), the
baseline (rig), RMS px and time:

- ours: ``calibrate_survey`` (grid finder, labelling, per-photo Tsai, joint solve; the time
  includes the finder);
- OpenCV: ``cv2.calibrateCamera`` per camera on OUR detections and labelling (the same dots in
  the board's frame), radial k1 k2 (CALIB_ZERO_TANGENT_DIST | CALIB_FIX_K3), fx and fy free as in
  BoofCV's; then ``cv2.stereoCalibrate`` (CALIB_USE_INTRINSIC_GUESS, the same model) for the rig;
  the time is the solve alone;
- BoofCV: the published values (intrinsic.yaml; stereo.yaml from all 13 pairs, ours from 6).

Then the per-photo check of the stated std (``--per-camera``): each photo solved alone, its f
against the multi-view f in units of its own stated std, for each lens model.

Usage: ``.venv/bin/python bench/real_photos.py [--sets sony,sony-boards,bumblebee] [--no-per-photo]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TREE = os.path.dirname(HERE)  # the source tree this script belongs to (a worktree, a git archive)


if __name__ == "__main__":
    from own_tree import bind_own_tree

    bind_own_tree()

from domino_grid.core.io.survey import load_survey  # noqa: E402
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey  # noqa: E402

DATA = os.path.join(TREE, "tests", "data", "real_photos")
SETS = {
    "sony": os.path.join(DATA, "sony_dsc_hx5v_square", "survey.json"),
    "sony-boards": os.path.join(DATA, "sony_dsc_hx5v_square", "survey_boards.json"),
    "bumblebee": os.path.join(DATA, "bumblebee2_square_stereo", "survey.json"),
}


def _yaml_numbers(path: str) -> dict:
    """The numbers of BoofCV's small YAML files, by path ("left/pinhole/fx"; lists under their key)."""
    out: dict = {}
    stack: list[tuple[int, str]] = []
    last = ""
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            indent = len(line) - len(line.lstrip())
            s = line.strip()
            if s.startswith("- "):
                out.setdefault(last, []).append(float(s[2:]))
                continue
            k, _, v = s.partition(":")
            while stack and stack[-1][0] >= indent:
                stack.pop()
            last = "/".join([x for _, x in stack] + [k])
            if v.strip():
                try:
                    out[last] = float(v)
                except ValueError:
                    out[last] = v.strip()
            else:
                stack.append((indent, k))
    return out


def boofcv_reference() -> dict:
    sony = _yaml_numbers(os.path.join(DATA, "sony_dsc_hx5v_square", "intrinsic.yaml"))
    st = _yaml_numbers(os.path.join(DATA, "bumblebee2_square_stereo", "stereo.yaml"))

    def cam(d, pre=""):
        return {
            "fx": d[pre + "pinhole/fx"],
            "fy": d[pre + "pinhole/fy"],
            "pp": (d[pre + "pinhole/cx"], d[pre + "pinhole/cy"]),
            "k": tuple(d[pre + "radial_tangential/radial"]),
        }

    base = np.linalg.norm([st["rightToLeft/x"], st["rightToLeft/y"], st["rightToLeft/z"]])
    return {"sony": cam(sony), "left": cam(st, "left/"), "right": cam(st, "right/"), "baseline_mm": float(base)}


def _by_camera(run):
    groups: dict[str, list] = {}
    for o in run.photos:
        groups.setdefault(o.survey_photo.physical_camera_id, []).append(o)
    return groups


def opencv_on_our_dots(run) -> dict:
    """cv2.calibrateCamera per camera_id (and stereoCalibrate for a left/right rig) on the dots and
    labelling of our run (points in the board's / sheet's frame)."""
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    out = {}
    t0 = time.perf_counter()
    for cid, outs in _by_camera(run).items():
        ok = [o for o in outs if o.status == "ok" and o.correspondences is not None]
        obj = [o.correspondences.points_world_m.astype(np.float32) for o in ok]
        img = [o.correspondences.points_px.astype(np.float32).reshape(-1, 1, 2) for o in ok]
        size = tuple(int(v) for v in ok[0].survey_photo.image_size_wh)
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
        out[cid] = {"rms": rms, "K": K, "dist": dist.ravel(), "n": len(ok), "obj": obj, "img": img, "names": ok}
        # square pixels as ours (fx = fy): what the aspect ratio is worth
        K0 = K.copy()
        K0[1, 1] = K0[0, 0]
        rms_sq, K_sq, _, _, _ = cv2.calibrateCamera(
            obj, img, size, K0, None, flags=flags | cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_USE_INTRINSIC_GUESS
        )
        out[cid]["square"] = {"rms": rms_sq, "K": K_sq}
    if {"left", "right"} <= set(out):
        L, R = out["left"], out["right"]
        by_board = {o.survey_photo.board_pose: k for k, o in enumerate(R["names"])}
        pairs = [
            (k, by_board[o.survey_photo.board_pose])
            for k, o in enumerate(L["names"])
            if o.survey_photo.board_pose in by_board
        ]
        obj = [L["obj"][a] for a, _ in pairs]
        il = [L["img"][a] for a, _ in pairs]
        # the right photo's dots in the left photo's order (the same board points)
        ir = []
        for a, b in pairs:
            pl, pr = L["obj"][a], R["obj"][b]
            idx = [int(np.argmin(np.linalg.norm(pr - p, axis=1))) for p in pl]
            ir.append(R["img"][b][idx])
        size = tuple(int(v) for v in L["names"][0].survey_photo.image_size_wh)
        rms, K1, d1, K2, d2, Rm, T, _, _ = cv2.stereoCalibrate(
            obj, il, ir, L["K"], L["dist"], R["K"], R["dist"], size,
            flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS,
            criteria=(cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, 200, 1e-10),
        )  # fmt: skip
        out["stereo"] = {"rms": rms, "K1": K1, "K2": K2, "d1": d1.ravel(), "d2": d2.ravel(), "T_m": T.ravel()}
    out["time_s"] = time.perf_counter() - t0
    return out


def _ours(run) -> dict:
    res = run.result
    cams: dict[str, dict] = {}
    for c, o in zip(res["cameras"], run.photos):
        if c["status"] == "ok":
            cams.setdefault(o.survey_photo.physical_camera_id, c)
    n_ok = {cid: sum(o.status == "ok" for o in outs) for cid, outs in _by_camera(run).items()}
    n_all = {cid: len(outs) for cid, outs in _by_camera(run).items()}
    return {"cams": cams, "n_ok": n_ok, "n_all": n_all}


def _camera_rms(run, cid: str) -> float:
    """RMS px over the solved photos of one physical camera."""
    sq = [
        x["rms_px"] ** 2
        for x, o in zip(run.result["cameras"], run.photos)
        if x["status"] == "ok" and o.survey_photo.physical_camera_id == cid
    ]
    return float(np.sqrt(np.mean(sq)))


def _fmt_k(k) -> str:
    return f"{k[0]:+.3f} {k[1]:+.3f}"


def report_set(name: str, path: str, ref: dict) -> dict:
    survey = load_survey(path)
    t0 = time.perf_counter()
    run = calibrate_survey(survey)
    t_ours = time.perf_counter() - t0
    ours = _ours(run)
    held_run = calibrate_survey(
        dataclasses.replace(survey, photos=tuple(dataclasses.replace(c, fit_sx=False) for c in survey.photos))
    )
    held = _ours(held_run)
    cv = opencv_on_our_dots(run)
    print(f"\n## {name}: {os.path.relpath(path, os.path.dirname(HERE))}")
    print(
        "| camera | photos solved | fx, fy px (ours / OpenCV / BoofCV) | principal point px "
        "(ours / OpenCV / BoofCV) | k1 k2 (ours as OpenCV / OpenCV / BoofCV) | RMS px (ours / OpenCV) |"
    )
    print("|---|---|---|---|---|---|")
    figures = {"time_ours_s": t_ours, "time_opencv_s": cv["time_s"]}
    for cid, c in ours["cams"].items():
        r = ref["sony"] if name.startswith("sony") else ref[cid]
        K, d = cv[cid]["K"], cv[cid]["dist"]
        pp = c["principal_point_px"]
        rms_ours = _camera_rms(run, cid)
        print(
            f"| {cid} | {ours['n_ok'][cid]}/{ours['n_all'][cid]} | {c['K_px'][0][0]:.1f}, {c['K_px'][1][1]:.1f} (std "
            f"{c['std'].get('f_px', float('nan')):.1f}) / {K[0, 0]:.1f}, {K[1, 1]:.1f} / {r['fx']:.1f}, {r['fy']:.1f} | "
            f"({pp[0]:.1f}, {pp[1]:.1f}) / ({K[0, 2]:.1f}, {K[1, 2]:.1f}) / ({r['pp'][0]:.1f}, {r['pp'][1]:.1f}) | "
            f"{_fmt_k(c['opencv_dist'])} / {_fmt_k(d)} / {_fmt_k(r['k'])} | {rms_ours:.3f} / {cv[cid]['rms']:.3f} |"
        )
        h = held["cams"][cid]
        hpp = h["principal_point_px"]
        print(
            f"|   (ours with sx held at 1, fit_sx false; fitted: sx {c['sx']:.5f} std {c['std'].get('sx', 0.0):.5f}, "
            f"OpenCV fx / fy {K[0, 0] / K[1, 1]:.5f}) | | {h['f_px']:.1f} | ({hpp[0]:.1f}, {hpp[1]:.1f}) | | "
            f"{_camera_rms(held_run, cid):.3f} |"
        )
        sq = cv[cid]["square"]
        print(
            f"|   (OpenCV with square pixels, fx = fy) | | {sq['K'][0, 0]:.1f} | ({sq['K'][0, 2]:.1f}, "
            f"{sq['K'][1, 2]:.1f}) | | {sq['rms']:.3f} |"
        )
        figures[cid] = {
            "sx": c["sx"],
            "sx_std": c["std"].get("sx"),
            "f_px": c["f_px"],
            "f_std_px": c["std"].get("f_px"),
            "pp": pp,
            "fx_ref": r["fx"],
            "pp_ref": r["pp"],
            "df_rel": c["f_px"] / r["fx"] - 1.0,
            "dpp_px": float(np.hypot(pp[0] - r["pp"][0], pp[1] - r["pp"][1])),
            "opencv_fx": float(K[0, 0]),
        }
    if "stereo" in cv:
        L, R = ours["cams"]["left"], ours["cams"]["right"]
        b = 1000 * float(np.linalg.norm(np.subtract(L["position_m"], R["position_m"])))
        sl = np.asarray(L["std"]["position_m"])
        b_cv = 1000 * float(np.linalg.norm(cv["stereo"]["T_m"]))
        print(
            f"\nbaseline: ours {b:.2f} mm / OpenCV stereoCalibrate {b_cv:.2f} mm (RMS {cv['stereo']['rms']:.3f} px; "
            f"fx {cv['stereo']['K1'][0, 0]:.1f}, {cv['stereo']['K2'][0, 0]:.1f}) / BoofCV {ref['baseline_mm']:.2f} mm "
            f"(13 pairs); our camera centre std (relative to the first board) {1000 * np.linalg.norm(sl):.2f} mm"
        )
        hb = 1000 * float(
            np.linalg.norm(np.subtract(held["cams"]["left"]["position_m"], held["cams"]["right"]["position_m"]))
        )
        print(f"baseline with sx held at 1 (fit_sx false): {hb:.2f} mm")
        figures["baseline_mm"] = b
        figures["baseline_opencv_mm"] = b_cv
    print(f"\ntime: ours {t_ours:.2f} s (finder + labelling + solves) / OpenCV {cv['time_s']:.3f} s (solve only)")
    return figures


def per_photo_check(name: str, path: str) -> None:
    """Each photo alone (--per-camera) against the multi-view f, in its own stated std, per lens model:
    the std with the square-pixel assumption's uncertainty (core.calib.tsai SX_PRIOR_STD, "after") and
    without it (the noise term alone, "before"); and the worst photo's f moved to the camera's
    aspect as OpenCV fits it (fx and fy free), to first order (``TsaiResult.sx_sensitivity``)."""
    from domino_grid.core.calib.tsai import SX_PRIOR_STD

    base = load_survey(path)
    print(f"\n### {name}: each photo alone against the multi-view f (|f_photo - f_mvsc| / std_photo)")
    print(
        "| lens model | multi-view f px | photos solved alone | within 1 std: before / after | within 3 std: before / "
        "after | worst before (photo: f, std, ratio) | worst after | std inflation median (max) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    notes = []
    for model in ("kappa1", "kappa1_kappa2"):
        s = dataclasses.replace(base, photos=tuple(dataclasses.replace(c, lens_model=model) for c in base.photos))
        multi_run = calibrate_survey(s)
        multi = multi_run.result
        cv = opencv_on_our_dots(multi_run)
        alone = calibrate_survey(s, PipelineOptions(joint=False))
        fm = {}
        for c, o in zip(multi["cameras"], s.photos):
            if c["status"] == "ok":
                fm[o.physical_camera_id] = c["f_px"]
        rows = []
        for o in alone.photos:
            cid = o.survey_photo.physical_camera_id
            if o.status != "ok" or cid not in fm:
                continue
            dy = float(o.camera.pixel_size_mm[1])
            after = float(o.tsai.std_of("f_mm")) / dy
            s_f = float(o.tsai.sx_sensitivity[o.tsai.param_names.index("f_mm")]) / dy
            before = float(np.sqrt(max(after**2 - (SX_PRIOR_STD * s_f) ** 2, 0.0)))
            f_px = float(o.camera.fx_px)
            K = cv[cid]["K"]
            sx_cv = float(K[0, 0] / K[1, 1])  # OpenCV's fx / fy: Tsai's sx
            d = abs(f_px - fm[cid])
            rows.append((o.name, f_px, before, after, d / before, d / after, s_f, f_px - s_f * (sx_cv - 1.0), sx_cv))
        if not rows:
            continue
        rb, ra = np.array([r[4] for r in rows]), np.array([r[5] for r in rows])
        wb, wa = max(rows, key=lambda r: r[4]), max(rows, key=lambda r: r[5])
        infl = np.array([r[3] / r[2] for r in rows])
        fm_txt = ", ".join(f"{v:.1f}" for v in fm.values())
        print(
            f"| {model} | {fm_txt} | {len(rows)}/{len(s.photos)} | {int(np.sum(rb <= 1))} / {int(np.sum(ra <= 1))} | "
            f"{int(np.sum(rb <= 3))} / {int(np.sum(ra <= 3))} | {wb[0]}: {wb[1]:.1f}, {wb[2]:.1f}, {wb[4]:.1f} | "
            f"{wa[0]}: {wa[1]:.1f}, {wa[3]:.1f}, {wa[5]:.1f} | x{np.median(infl):.2f} (x{infl.max():.2f}) |"
        )
        cid_w = next(o.survey_photo.physical_camera_id for o in alone.photos if o.name == wb[0])
        notes.append(
            f"{model}: worst photo {wb[0]}: df/dsx {wb[6]:.0f} px; at OpenCV's aspect of camera {cid_w!r} (sx = fx / fy "
            f"= {wb[8]:.4f}) its f would be {wb[7]:.1f} px (first order), its camera's multi-view f {fm[cid_w]:.1f} px"
        )
    for n in notes:
        print(f"- {n}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--no-per-photo", action="store_true")
    args = ap.parse_args()
    ref = boofcv_reference()
    print(f"load: {os.getloadavg()[0]:.1f} (1-min average, {os.cpu_count()} cores)")
    for name in args.sets.split(","):
        report_set(name, SETS[name], ref)
    if not args.no_per_photo:
        for name in ("sony", "bumblebee"):
            if name in args.sets.split(","):
                per_photo_check(name, SETS[name])


if __name__ == "__main__":
    main()
