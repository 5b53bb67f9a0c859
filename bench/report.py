"""Benchmark: the calibration report's cost at 12, 50 and 200 cameras, beside the pipeline it reports on.

Run: ``.venv/bin/python bench/report.py [--cameras 12 50 200] [--repeat 2]``

Sites: ``core.sim.synthetic.simulated_site`` loops (measured points, no photos; 0.5 mm / 0.0005 deg
per adjoinment so that a 200-camera loop stays matchable, a surveyed tile every 10 cameras and a
check tile every 40). Per size, interleaved in one run: ``calibrate_survey`` (the pipeline), then
``write_report`` as ``calibrate`` calls it (per-camera figures for the flagged cameras and the worst
few above core.report.FIGURE_LIMIT cameras) and with ``all_figures=True`` (every camera's figure,
what the report drew before), the best of ``--repeat`` runs each, and the size of report.html.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

from domino_grid.core.calib.joint import network_report_inputs  # noqa: E402
from domino_grid.core.io.survey import parse_survey  # noqa: E402
from domino_grid.core.pipeline import calibrate_survey  # noqa: E402
from domino_grid.core.report import write_report  # noqa: E402
from domino_grid.core.report.verdict import verdict_for_run  # noqa: E402
from domino_grid.core.sim.synthetic import simulated_site  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cameras", type=int, nargs="+", default=[12, 50, 200])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    print(
        "| cameras | calibrate_survey s | report s (default) | report s (all figures) | per-camera figures | report.html MB | verdict |"
    )
    print("|---|---|---|---|---|---|---|")
    for n in args.cameras:
        net = simulated_site(
            n, seed=1, n_surveyed=max(2, n // 10), sigma_px=0.15, sigma_adjoin_m=0.0005, sigma_adjoin_yaw_deg=0.0005
        )
        dotted = [p.id for p in net.placements_nominal if p.kind == "dotted" and not p.surveyed]
        survey = parse_survey(
            net.survey_dict(check_ids=dotted[:: max(1, 4 * len(dotted) // max(n, 1))][: max(1, n // 40)])
        )
        t = time.perf_counter()
        run = calibrate_survey(survey)
        t_cal = time.perf_counter() - t
        verdict = verdict_for_run(run)
        net_in = network_report_inputs(run)
        times = {False: [], True: []}
        sizes, n_figs = {}, {}
        with tempfile.TemporaryDirectory(prefix="domino_bench_report_") as tmp:
            for r in range(args.repeat):
                for all_figs in (False, True):
                    out = pathlib.Path(tmp) / f"{int(all_figs)}_{r}"
                    t = time.perf_counter()
                    path = write_report(out, run.result, run=run, network=net_in, verdict=verdict, all_figures=all_figs)
                    times[all_figs].append(time.perf_counter() - t)
                    html = path.read_text()
                    sizes[all_figs] = len(html) / 1e6
                    n_figs[all_figs] = html.count('alt="residuals of ')
        print(
            f"| {n} | {t_cal:.2f} | {min(times[False]):.2f} | {min(times[True]):.2f} | {n_figs[False]} of {n} "
            f"| {sizes[False]:.2f} ({sizes[True]:.2f} with all) | {verdict.word} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
