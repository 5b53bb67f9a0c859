"""Benchmark: hostile inputs and careless use, this checkout side by side with another (e.g. main).

Run: ``.venv/bin/python bench/hostile.py [--baseline main] [--data DIR] [--only ID,ID] [--ctrl-c 50]
[--md docs/benchmarks/hostile.md]``

Every case of tests/core/hostile_cases.py (issue 14's classes: names used as paths, outputs over
inputs and over each other, silently wrong cameras, one camera losing the run, tracebacks,
disk full, Ctrl-C, closed pipes) runs on the real command line, once with this checkout and once
with the baseline (``git archive <ref>`` of this repository, run with the same venv), on fresh
copies of one data folder: by default a 4-camera survey with numpy-rendered photos
(core.sim.demo.write_photo_survey); ``--data out/demo`` uses the demo's Cycles photos (a
``survey_points.json`` is derived from its result.json when missing). The table says, per case,
whether the promise held and what happened.

``--ctrl-c N``: also N Ctrl-C moments spread evenly over a whole ``calibrate`` run (with the .blend:
Blender's start-up is the dangerous window), counted: exit 130 / crash / swallowed.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "core"))

import hostile_cases as hc  # noqa: E402

SITE = ROOT / "core" / "assets" / "sample_site" / "site.json"


def snapshot(ref: str) -> str:
    """A folder holding ``domino_grid`` = ``git archive ref`` of this repository."""
    parent = pathlib.Path(tempfile.mkdtemp(prefix="domino_base_"))
    (parent / "domino_grid").mkdir()
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", ref], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(parent / "domino_grid")], input=arch, check=True)
    return str(parent)


def prepare_data(data: str | None) -> pathlib.Path:
    if data is None:
        from domino_grid.core.sim.demo import write_photo_survey

        d = pathlib.Path(tempfile.mkdtemp(prefix="domino_hostile_data_"))
        write_photo_survey(d, 4)
        return d
    d = pathlib.Path(data)
    if not (d / "survey_points.json").exists():
        _points_from_result(d)
    return d


def _points_from_result(d: pathlib.Path) -> None:
    """survey_points.json: each photo replaced by its grid's dots projected through the camera of
    the folder's result.json (a calibrated run of survey.json)."""
    import numpy as np

    from domino_grid.core.geometry.camera_model import TsaiCamera
    from domino_grid.core.target import GridSpec

    s = json.loads((d / "survey.json").read_text())
    r = {c["name"]: c for c in json.loads((d / "result.json").read_text())["cameras"]}
    for c in s["cameras"]:
        cam = TsaiCamera.from_dict(r[c["name"]])
        g = c["grid"]
        grid = GridSpec(g["rows"], g["cols"], g["origin_m"], g["row_step_m"], g["col_step_m"])
        uv = cam.project(grid.points_world_m()) + np.random.default_rng(0).normal(0, 0.05, (grid.n_points, 2))
        c.pop("image")
        c["points_px"] = uv.tolist()
    (d / "survey_points.json").write_text(json.dumps(s))


def ctrl_c_sweep(ctx: hc.Ctx, n: int) -> dict:
    d = ctx.fresh("ctrl_c_sweep")
    argv = ["calibrate", d / "survey.json", "--out", d / "C", "--quiet"]
    durs = []
    for _ in range(3):  # the shortest of three runs: moments past the end would test nothing
        t0 = time.time()
        full = ctx.run(argv)
        durs.append(time.time() - t0)
    dur = min(durs)
    counts = {"exit 130": 0, "finished first (exit 0)": 0, "crash": 0, "swallowed": 0, "other": 0}
    for k in range(n):
        code, err, sent = hc.run_with_interrupt(ctx, argv, dur * (k + 0.5) / n)
        if not sent:
            counts["finished first (exit 0)" if code == 0 else "other"] += 1
        elif hc.interrupt_ok(code, err, sent):
            counts["exit 130"] += 1
        elif code < 0 or code in (134, 139) or "Segmentation" in err or "Traceback" in err:
            counts["crash"] += 1
        elif code == 0:
            counts["swallowed"] += 1
        else:
            counts["other"] += 1
    return {"run_s": round(dur, 1), "full_exit": full.returncode, **counts}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main", help="git ref to compare with ('' for none)")
    ap.add_argument("--data", default=None, help="data folder (default: a generated 4-camera photo survey)")
    ap.add_argument("--only", default="", help="comma-separated case ids")
    ap.add_argument("--ctrl-c", type=int, default=0, metavar="N", help="Ctrl-C moments over a whole run")
    ap.add_argument("--md", default=None, help="also write the table as Markdown here")
    args = ap.parse_args()
    data = prepare_data(args.data)
    try:
        import bpy  # noqa: F401

        blend = True
    except ImportError:
        blend = False
    sides = [("this", None)] + ([(args.baseline, snapshot(args.baseline))] if args.baseline else [])
    table = []
    only = {s for s in args.only.split(",") if s}
    for cid, klass, fn in hc.cases(str(SITE)):
        if only and cid not in only:
            continue
        row = [cid, klass]
        for _, code in sides:
            ctx = hc.Ctx(data=data, code_parent=code, blend=blend)
            t0 = time.time()
            try:
                held, note = fn(ctx)
            except Exception as exc:  # noqa: BLE001 - a case that cannot even run did not hold
                held, note = False, f"case error: {type(exc).__name__}: {exc}"
            row.append((held, note, time.time() - t0))
        table.append(row)
        cells = " | ".join(f"{'held' if h else 'NOT HELD'}: {n[:110]}" for h, n, _ in row[2:])
        print(f"{cid:28s} {klass:15s} {cells}", flush=True)
    held = [sum(r[2 + k][0] for r in table) for k in range(len(sides))]
    print("\nheld: " + ", ".join(f"{name} {h}/{len(table)}" for (name, _), h in zip(sides, held)))
    sweep = {}
    if args.ctrl_c:
        for name, code in sides:
            sweep[name] = ctrl_c_sweep(hc.Ctx(data=data, code_parent=code, blend=blend), args.ctrl_c)
            print(f"Ctrl-C x{args.ctrl_c} ({name}): {sweep[name]}", flush=True)
    if args.md:
        lines = [
            "| case | class | " + " | ".join(n for n, _ in sides) + " |",
            "|---|---|" + "---|" * len(sides),
        ]
        for r in table:
            lines.append(
                f"| {r[0]} | {r[1]} | "
                + " | ".join(f"{'held' if h else '**not held**'}: {n.replace('|', '/')}" for h, n, _ in r[2:])
                + " |"
            )
        lines.append("")
        lines.append("held: " + ", ".join(f"{name} {h}/{len(table)}" for (name, _), h in zip(sides, held)))
        for name, sw in sweep.items():
            lines.append(f"\nCtrl-C at {args.ctrl_c} moments of a `calibrate` run ({name}): {sw}")
        pathlib.Path(args.md).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
