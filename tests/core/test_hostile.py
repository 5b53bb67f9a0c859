"""Hostile inputs and careless use on the real command line (tests/core/hostile_cases.py): every class
of docs/promises.md, with real OS errors (a file-size limit for a full disk, signals, a closed
pipe, FIFOs and devices, sparse 6 GB files), no mocks. The whole table, side by side with main, and
Ctrl-C at 50 moments: bench/hostile.py."""

import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import hostile_cases as hc  # noqa: E402

from domino_grid.core.sim.demo import write_photo_survey  # noqa: E402

SITE = pathlib.Path(__file__).resolve().parents[2] / "core" / "assets" / "sample_site" / "site.json"

pytestmark = pytest.mark.skipif(
    sys.platform == "win32" or "bpy" in sys.modules and not sys.executable.endswith(("python", "python3")),
    reason="runs `python -m domino_grid` in subprocesses (POSIX signals and rlimits)",
)

# one or two per class: the rest run in bench/hostile.py (every case, against main too)
CI_CASES = [
    "name-traversal",
    "name-odd",
    "findgrid-json-onto-image",
    "export-onto-survey",
    "same-stem-surveys",
    "concurrent-runs",
    "killed-run",
    "input-in-out-set",
    "points-outside-frame",
    "typo-survyed",
    "sigma-px-flags",
    "truncated-photo",
    "huge-png-header",
    "6gb-photo",
    "absurd-dot",
    "out-unwritable",
    "long-names",
    "export-bad-paths",
    "json-100000-deep",
    "site-utf16-latin1",
    "duplicate-keys",
    "plan-resolution",
    "disk-full-calibrate",
    "ctrl-c",
    "closed-stderr",
    "sigterm",
]


@pytest.fixture(scope="module")
def ctx(tmp_path_factory):
    data = tmp_path_factory.mktemp("hostile_data")
    write_photo_survey(data, 4)
    # lean: no .blend where the case is not about Blender (the Ctrl-C case always writes one, with
    # bpy: Blender's start-up is its dangerous window); bench/hostile.py writes them everywhere
    return hc.Ctx(data=data, scratch=tmp_path_factory.mktemp("hostile"), blend=False)


CASES = {cid: fn for cid, _, fn in hc.cases(str(SITE))}


@pytest.mark.parametrize("case_id", CI_CASES)
def test_promise_holds(ctx, case_id):
    held, note = CASES[case_id](ctx)
    assert held, note
