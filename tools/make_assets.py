"""Regenerate the embedded sample site in assets/sample_site/ from core/sim/sample_site.py.

Usage: .venv/bin/python tools/make_assets.py   (tests/core/test_assets.py checks the files are current)
"""

import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT.parent))

from domino_grid.core.sim.sample_site import write_sample_site  # noqa: E402

if __name__ == "__main__":
    print(write_sample_site(ROOT / "assets" / "sample_site"))
