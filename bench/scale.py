"""Benchmark: `calibrate` at scale, end to end, beside an independent exact ML solve.

Run: ``.venv/bin/python bench/scale.py [--sizes 50 200 500 1000] [--constructions chain ring]
[--baseline-tree DIR] [--md FILE]``

For every construction and size, one run (all in one process, interleaved):

- builds the survey with core/sim/synthetic and writes it as survey.json with ``points_px`` given:
  ``chain`` = :func:`leapfrog_chain_site` (a leapfrog through a building: one long OPEN chain of
  placements, 1 or 2 blank link tiles between views, ~5.6 placements a camera: 1,121 for 200
  cameras, no loop, no survey); ``ring`` = :func:`simulated_site` ``shape="loop", close_loop=True``,
  ``sigma_adjoin_yaw_deg=RING_YAW_DEG``
  (a long chain of tiles closing on itself, 4 placements a camera); ``overlap`` = a corridor of
  overlapping views (``advance=1``: every tile seen in two steps, so the knocked-tile test runs);
- times ``python -m domino_grid calibrate survey.json --out DIR --timing`` as a subprocess (wall
  clock and the child's CPU time; every output on: result.json, report.html, calibrated.blend when
  bpy imports), and reads its breakdown (``--timing``) and result.json;
- with ``--baseline-tree DIR`` (a checkout of another commit), times the same command of that tree
  on the same survey right before ours (interleaved: the machine's load hits both alike);
- solves the same survey with bench/exact_ml.py (independent code: own model, finite-difference
  Jacobian, Gauss-Newton with a sparse direct solve to a decrement < 1e-9, truth-free OpenCV start);
- scores every answer against the truth: world error = the TRUE dot images back-projected through
  the estimated cameras onto the floor, against the TRUE dot positions (RMS over every dot, mm).

The ratio column is calibrate's world error over the exact solve's (target: <= 1.05 at every size);
``dcost`` is calibrate's answer priced by the exact solve's cost minus that solve's optimum (chi^2/2
units; calibrate weights each photo by its own estimated noise, so a few units are expected).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from exact_ml import ExactML  # noqa: E402

from domino_grid.core.geometry.camera_model import TsaiCamera  # noqa: E402
from domino_grid.core.io.survey import write_json  # noqa: E402
from domino_grid.core.sim.synthetic import leapfrog_chain_site, simulated_site  # noqa: E402

SIGMA_PX = 0.15
#: Yaw std per adjoinment of the ring (truth and prior): 0.4 m of drift at 1,000 cameras. With the
#: generator's default 0.05 deg (``--ring-yaw-deg 0.05``) a 1,000-camera ring without a surveyed
#: tile drifts by metres (nominal to true up to 6 m; docs/benchmarks/scale.md has both).
RING_YAW_DEG = 0.005


def build(construction: str, n: int, seed: int, ring_yaw_deg: float = RING_YAW_DEG):
    if construction == "chain":
        return leapfrog_chain_site(n, seed=seed, sigma_px=SIGMA_PX)
    if construction == "ring":
        return simulated_site(
            n, seed=seed, shape="loop", close_loop=True, sigma_px=SIGMA_PX, sigma_adjoin_yaw_deg=ring_yaw_deg
        )
    if construction == "overlap":  # a corridor whose views overlap: every tile in two steps (knock tests)
        return simulated_site(n, seed=seed, shape="corridor", advance=1, sigma_px=SIGMA_PX)
    raise ValueError(construction)


def world_error_mm(net, cameras: dict) -> tuple[float, int]:
    """RMS floor error (mm) over every dot of the cameras given ({name: TsaiCamera}); missing count."""
    sq, missing = [], 0
    for j, ph in enumerate(net.photos):
        cam = cameras.get(ph.name)
        if cam is None:
            missing += 1
            continue
        B = cam.backproject_to_plane(ph.points_px_true, 0.0)
        sq.append(np.sum((B[:, :2] - net.true_world_points(j)[:, :2]) ** 2, axis=1))
    e = np.concatenate(sq) if sq else np.array([np.nan])
    return float(np.sqrt(np.mean(e)) * 1000.0), missing


def run_calibrate(
    python: str, survey: pathlib.Path, out: pathlib.Path, env: dict, timing: bool, extra: tuple = ()
) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [python, "-m", "domino_grid", "calibrate", str(survey), "--out", str(out), "--quiet", *extra]
    if timing:
        cmd.append("--timing")
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    res = {"wall_s": wall, "cpu_s": cpu, "exit": p.returncode, "stderr": p.stderr, "stdout": p.stdout}
    for line in p.stderr.splitlines():
        if line.startswith("timing "):
            res["timing"] = json.loads(line[len("timing ") :])
    rp = out / "result.json"
    res["result"] = json.loads(rp.read_text()) if rp.is_file() else None
    return res


def score_result(net, result: dict | None) -> tuple[float, int]:
    if result is None:
        return float("nan"), len(net.photos)
    cams = {c["name"]: TsaiCamera.from_dict(c) for c in result["cameras"] if c["status"] == "ok"}
    return world_error_mm(net, cams)


def warn_text(res: dict) -> str:
    s = (res.get("result") or {}).get("summary", {})
    w = [x for x in s.get("warnings", []) if "converge" in x]
    return "warned" if w or s.get("converged") is False else "-"


def fmt_breakdown(t: dict | None) -> str:
    if not t:
        return ""
    keys = [
        ("read", "read"),
        ("per_camera", "tsai"),
        ("joint", "joint"),
        ("result_json", "json"),
        ("report", "report"),
        ("blend", "blend"),  # with the .blend in a child process: the child's seconds, beside the report
        ("blend_wait", "blend wait"),  # the parent's wait for that child after the report
    ]
    out = [f"{lab} {t[k]:.2f}" for k, lab in keys if k in t]
    j = t.get("joint_phases") or {}
    if j:
        out.append("[" + ", ".join(f"{k} {v:.2f}" for k, v in j.items()) + "]")
    return "; ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 500, 1000])
    ap.add_argument(
        "--constructions", nargs="+", default=["chain", "overlap", "ring"], choices=["chain", "overlap", "ring"]
    )
    ap.add_argument(
        "--chain-sizes",
        type=int,
        nargs="+",
        default=[200],
        help="sizes of the open chain (default 200: 1,121 placements; longer open chains with no surveyed "
        "tile drift by metres and the joint solve is rightly rejected)",
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline-tree", help="checkout of the commit to compare with (its calibrate, same venv)")
    ap.add_argument("--baseline-sizes", type=int, nargs="*", help="sizes to run the baseline on (default: all)")
    ap.add_argument("--tree", help="checkout whose calibrate is measured (default: the installed domino_grid)")
    ap.add_argument(
        "--same-cost",
        action="store_true",
        help="calibrate with --sigma-px 0.15 instead (no noise estimation, no per-photo weights: the exact "
        "solve's cost) to compare like with like; no baseline",
    )
    ap.add_argument("--ring-yaw-deg", type=float, default=RING_YAW_DEG, help="yaw std per adjoinment of the ring")
    ap.add_argument("--no-exact", action="store_true", help="skip the exact ML reference")
    ap.add_argument("--keep", help="folder to keep the surveys and outputs in (default: a temporary one)")
    ap.add_argument("--md", help="append the table to this markdown file")
    args = ap.parse_args(argv)
    python = sys.executable
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    work = pathlib.Path(args.keep) if args.keep else pathlib.Path(tempfile.mkdtemp(prefix="domino_scale_"))
    work.mkdir(parents=True, exist_ok=True)

    def tree_env(tree: str, name: str) -> dict:
        shim = work / name
        shim.mkdir(exist_ok=True)
        link = shim / "domino_grid"
        if link.is_symlink():
            link.unlink()
        link.symlink_to(pathlib.Path(tree).resolve())
        return dict(env, PYTHONPATH=str(shim))

    base_env = tree_env(args.baseline_tree, "baseline_path") if args.baseline_tree else None
    if args.tree:
        env = tree_env(args.tree, "tree_path")
    print(f"machine load (1 min) at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    rows = []
    hdr = (
        f"{'construction':12s} {'cams':>5s} {'plc':>5s} | {'calibrate s':>11s} {'cpu s':>6s} {'world mm':>9s} "
        f"{'/ML':>6s} {'dcost':>8s} {'warn':>6s} | {'base s':>7s} {'cpu s':>6s} {'world mm':>9s} {'/ML':>6s} | "
        f"{'exact s':>7s} {'cpu s':>6s} {'world mm':>9s} {'it':>3s} | breakdown (s)"
    )
    print(hdr)
    print("-" * len(hdr))
    for construction in args.constructions:
        for n in args.chain_sizes if construction in ("chain", "overlap") else args.sizes:
            net = build(construction, n, args.seed, args.ring_yaw_deg)
            d = work / f"{construction}{n}"
            d.mkdir(exist_ok=True)
            survey = net.survey_dict()
            sp_ = d / "survey.json"
            write_json(sp_, survey)
            base = None
            if base_env is not None and (args.baseline_sizes is None or n in args.baseline_sizes):
                base = run_calibrate(python, sp_, d / "out_base", base_env, timing=False)
            extra = ("--sigma-px", str(SIGMA_PX)) if args.same_cost else ()
            ours = run_calibrate(python, sp_, d / ("out_same" if args.same_cost else "out"), env, True, extra)
            ex = None
            if not args.no_exact:
                ml = ExactML(survey, SIGMA_PX)
                ex = ml.solve()
                cams = {name: TsaiCamera(sx=1.0, **c) for name, c in zip(ml.names, ml.cameras(ex["x"]))}
                ex["world_mm"], _ = world_error_mm(net, cams)
                joint = ours["result"] and ours["result"]["summary"].get("solver") != "per-camera"
                ex["dcost_ours"] = ml.cost(ml.x_from_result(ours["result"])) - ex["cost"] if joint else float("nan")
            w_ours, miss = score_result(net, ours["result"])
            w_base = score_result(net, base["result"])[0] if base else float("nan")
            w_ml = ex["world_mm"] if ex else float("nan")
            row = {
                "construction": construction,
                "cameras": n,
                "placements": len(net.placements_nominal),
                "ours": {k: ours[k] for k in ("wall_s", "cpu_s", "exit")} | {"world_mm": w_ours, "missing": miss},
                "timing": ours.get("timing"),
                "base": ({k: base[k] for k in ("wall_s", "cpu_s", "exit")} | {"world_mm": w_base}) if base else None,
                "exact": {
                    k: ex[k]
                    for k in ("time_s", "cpu_s", "iterations", "converged", "decrement", "world_mm", "dcost_ours")
                }
                if ex
                else None,
                "warn": warn_text(ours),
            }
            rows.append(row)
            bs = f"{base['wall_s']:7.1f} {base['cpu_s']:6.1f} {w_base:9.1f} {w_base / w_ml:6.2f}" if base else " " * 33
            es = (
                f"{ex['time_s']:7.1f} {ex['cpu_s']:6.1f} {w_ml:9.1f} {ex['iterations']:3d}"
                + ("" if ex["converged"] else "!")
                if ex
                else " " * 29
            )
            print(
                f"{construction:12s} {n:5d} {row['placements']:5d} | {ours['wall_s']:11.1f} {ours['cpu_s']:6.1f} "
                f"{w_ours:9.1f} {w_ours / w_ml:6.2f} {ex['dcost_ours'] if ex else float('nan'):8.1f} "
                f"{row['warn']:>6s} | {bs} | {es} | {fmt_breakdown(ours.get('timing'))}",
                flush=True,
            )
            if ours["exit"] not in (0, 1) or ours["result"] is None:
                print(ours["stderr"][-2000:])
    print(f"machine load (1 min) at end: {os.getloadavg()[0]:.1f}")
    (work / "scale.json").write_text(json.dumps(rows, indent=1, default=float))
    print(f"rows written to {work / 'scale.json'}")
    if args.md:
        with open(args.md, "a") as fh:
            fh.write("\n" + hdr + "\n")
            for r in rows:
                fh.write(json.dumps(r, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
