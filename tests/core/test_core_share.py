"""tools/test.sh shares tests/core between its two Blender halves (tests/conftest.py CORE_SHARE_VAR): each
test runs in exactly one of them, whatever the order either collects them in."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
FILES = ["tests/core/test_layout.py", "tests/core/test_camera_model.py"]


def _collected(share: str, files: list[str]) -> set[str]:
    env = {**os.environ, "DOMINO_CORE_SHARE": share}
    args = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", "--rootdir", str(ROOT)]
    done = subprocess.run([*args, *files], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return {line for line in done.stdout.splitlines() if re.match(r"tests/core/\S+::", line)}


@pytest.mark.skipif(
    "bpy" in sys.modules and not sys.executable.endswith(("python", "python3")),
    reason="inside a Blender binary sys.executable is Blender (CI runs this in the bpy venv)",
)
def test_each_core_test_runs_in_exactly_one_share_in_any_collection_order():
    every = _collected("", FILES)
    one, two = _collected("1/2", FILES), _collected("2/2", list(reversed(FILES)))
    assert len(every) > 40 and one and two
    assert one | two == every and not one & two
    assert abs(len(one) - len(two)) < 0.3 * len(every)  # a hash, about half each
