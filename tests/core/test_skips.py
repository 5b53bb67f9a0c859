"""Every skip in tests/ is one CI still runs or one that is right to skip (docs/blender.md, "Tests").

CI (tools/test.sh) runs the whole suite through tests/run_in_blender.py, with bpy loaded in the
interpreter: a test that skips "when bpy is imported" never runs there unless something runs it in a
fresh interpreter. A new skip condition has to say here which of the two it is.
"""

import pathlib
import re

TESTS = pathlib.Path(__file__).resolve().parents[1]
SKIP = re.compile(r"pytest\.(mark\.skipif|mark\.skip\b|skip\(|importorskip)")

#: file -> why its skips are fine (each line of the file with a skip must be counted here).
ALLOWED = {
    # skipped with bpy loaded (CI): test_the_tests_above_in_a_fresh_interpreter runs them there in a fresh
    # interpreter of the same Python and fails on any skip; it skips itself where they run directly
    "core/test_calibrate_blend_child.py": 3,
    # Windows (no POSIX signals / rlimits) or a real Blender binary (sys.executable cannot run -m domino_grid)
    "core/test_hostile.py": 1,
    # a real Blender binary (sys.executable cannot run pytest); CI runs it in the bpy venv
    "core/test_core_share.py": 1,
    # playwright and chromium are in the main venv only: tools/test.sh sets DOMINO_BROWSER_TESTS=require
    # there (a missing browser fails), the Blender 4.2 venv skips them
    "browser/conftest.py": 1,
}


def test_every_skip_is_run_elsewhere_or_right_to_skip():
    found = {}
    for p in sorted(TESTS.rglob("*.py")):
        n = sum(1 for line in p.read_text().splitlines() if SKIP.search(line))
        if n:
            found[p.relative_to(TESTS).as_posix()] = n
    assert found == ALLOWED, (
        "a skip was added or removed: make the test run in CI (a fresh-interpreter wrapper, as "
        f"test_calibrate_blend_child.py has) or say why it is right to skip in ALLOWED; found {found}"
    )
