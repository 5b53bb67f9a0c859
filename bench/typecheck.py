"""Cost of the type check of core/ that tools/test.sh runs: mypy with pyproject.toml's settings
against the baseline that follows numpy / scipy / OpenCV's stubs (the configuration judged over the
CI budget before), both from a cold cache (what a fresh CI machine pays) and warm, interleaved in
one run so that the machine's load falls on both alike.

CPU time is the child process's user + system time (resource.getrusage), the figure that load
inflates least; wall time is printed beside it. Each run gets an empty cache folder of its own.

Usage: .venv/bin/python bench/typecheck.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _baseline_config(folder: Path) -> Path:
    """pyproject.toml's [tool.mypy] without ``follow_imports_for_stubs``: numpy's and OpenCV's .pyi
    stubs are then followed (mypy applies ``follow_imports = "skip"`` to .py files only)."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    mypy = text[text.index("[tool.mypy]") :]
    lines = [ln for ln in mypy.splitlines() if not ln.startswith("follow_imports_for_stubs")]
    cfg = folder / "baseline.toml"
    cfg.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return cfg


def _run(config: Path, cache: Path) -> tuple[float, float, int]:
    """(CPU s, wall s, error count) of one mypy run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(config), "--cache-dir", str(cache)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    m = re.search(r"Found (\d+) errors?", out.stdout)
    return cpu, wall, int(m.group(1)) if m else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        configs = {
            "ours (stubs skipped)": ROOT / "pyproject.toml",
            "baseline (stubs followed)": _baseline_config(folder),
        }
        rows: dict[str, list[tuple[float, float, int]]] = {k: [] for k in configs}
        warm: dict[str, tuple[float, float, int]] = {}
        for r in range(args.rounds):
            for name, cfg in configs.items():
                cache = folder / f"cache-{r}-{len(rows[name])}-{name.split()[0]}"
                rows[name].append(_run(cfg, cache))
                if r == args.rounds - 1:
                    warm[name] = _run(cfg, cache)
        print(f"load average {os.getloadavg()[0]:.1f} (2 cores), {args.rounds} cold runs each, interleaved")
        print(
            f"{'configuration':28s} {'cold CPU s (min/med)':>22s} {'cold wall s':>12s} {'warm CPU s':>11s} {'errors':>7s}"
        )
        for name, rs in rows.items():
            cpu = sorted(c for c, _, _ in rs)
            wall = sorted(w for _, w, _ in rs)
            print(
                f"{name:28s} {cpu[0]:10.1f} / {cpu[len(cpu) // 2]:<9.1f} {wall[len(wall) // 2]:12.1f} "
                f"{warm[name][0]:11.2f} {rs[0][2]:7d}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
