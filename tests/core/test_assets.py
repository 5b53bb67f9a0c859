"""The embedded sample site in assets/ is what core/sim/sample_site.py generates (so it can be rebuilt)."""

import json
import pathlib

import cv2
import numpy as np

from domino_grid.core.plan.site import load_site
from domino_grid.core.sim.sample_site import write_sample_site

ASSETS = pathlib.Path(__file__).resolve().parents[2] / "assets" / "sample_site"


def test_sample_site_assets_are_current(tmp_path):
    fresh = pathlib.Path(write_sample_site(tmp_path))
    assert json.loads((ASSETS / "site.json").read_text()) == json.loads(fresh.read_text()), (
        "assets/sample_site is stale: run .venv/bin/python tools/make_assets.py"
    )
    a = cv2.imread(str(ASSETS / "floorplan.png"))
    b = cv2.imread(str(tmp_path / "floorplan.png"))
    assert a is not None and a.shape == b.shape and np.abs(a.astype(int) - b).max() <= 1


def test_sample_site_is_the_papers_kind_of_site():
    site = load_site(ASSETS / "site.json")
    lo, hi = np.min(site.floor_m, axis=0), np.max(site.floor_m, axis=0)
    assert np.allclose(hi - lo, [11.5, 14.5], atol=0.5)
    assert len(site.cameras) == 12 and len(site.walls_m) >= 4
    assert all(2.4 <= c.position_m[2] <= 3.1 for c in site.cameras)
    assert site.inventory.dotted == 8
    assert sum(f.stat().st_size for f in ASSETS.iterdir()) < 10e6
