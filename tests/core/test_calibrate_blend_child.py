"""`calibrate` writes calibrated.blend in a forked child beside the report (commands.calibrate
BLEND_IN_CHILD): the file arrives, the parent never loads bpy, and the child's failures (Blender's
error, a crash, a bug) end the run with exit 1 and a sentence, nothing committed."""

import importlib.util
import json
import os
import signal
import sys

import pytest

from domino_grid import cli
from domino_grid.commands import calibrate as calibrate_cmd
from domino_grid.core.errors import OutputError
from domino_grid.core.sim.synthetic import points_survey_dict

_CHILD = calibrate_cmd._blend_in_child()
needs_child = pytest.mark.skipif(not _CHILD, reason="needs fork (Linux) and bpy not loaded")


def _survey(tmp_path):
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(points_survey_dict(2, seed=0, sigma_px=0.1)))
    return p


def _fake_blend(monkeypatch, write):
    monkeypatch.setattr(calibrate_cmd, "have_bpy", lambda: True)
    monkeypatch.setattr(calibrate_cmd, "_write_blend", lambda run_, path, **kw: write(path))


@needs_child
def test_child_writes_the_blend_and_the_run_commits_it(tmp_path, monkeypatch, capsys):
    survey = _survey(tmp_path)
    parent = os.getpid()

    def write(path):
        assert os.getpid() != parent  # in the child
        path.write_bytes(b"BLENDER-fake")

    _fake_blend(monkeypatch, write)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--quiet", "--timing"]) == 0
    assert (out / "calibrated.blend").read_bytes() == b"BLENDER-fake"
    assert (out / "result.json").is_file() and (out / "report.html").is_file()
    timing = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("timing ")]
    assert '"blend":' in timing[0] and '"blend_wait":' in timing[0]


@needs_child
def test_in_process_when_the_child_is_off(tmp_path, monkeypatch):
    survey = _survey(tmp_path)
    parent = os.getpid()
    seen = []

    def write(path):
        seen.append(os.getpid())
        path.write_bytes(b"BLENDER-fake")

    _fake_blend(monkeypatch, write)
    monkeypatch.setattr(calibrate_cmd, "BLEND_IN_CHILD", False)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"]) == 0
    assert seen == [parent] and (out / "calibrated.blend").is_file()


def _raise_output_error(path):
    raise OutputError(f"Blender could not write {path}: No space left on device")


def _crash(path):
    os.kill(os.getpid(), signal.SIGKILL)


def _bug(path):
    raise ZeroDivisionError("a bug in the scene code")


@needs_child
@pytest.mark.parametrize(
    "write, words",
    [
        (_raise_output_error, "No space left on device"),
        (_crash, "Blender stopped (signal 9) while writing calibrated.blend"),
    ],
)
@needs_child
def test_a_failed_child_fails_the_run_and_commits_nothing(tmp_path, monkeypatch, capsys, write, words):
    survey = _survey(tmp_path)
    _fake_blend(monkeypatch, write)
    out = tmp_path / "out"
    code = cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"])
    assert code == 1
    assert words in capsys.readouterr().err
    assert not (out / "result.json").exists() and not (out / "calibrated.blend").exists()


@needs_child
def test_a_bug_in_the_child_surfaces_with_its_traceback(tmp_path, monkeypatch):
    """As a bug in the same process would: an internal error with the child's traceback."""
    survey = _survey(tmp_path)
    _fake_blend(monkeypatch, _bug)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="(?s)writing calibrated.blend failed.*ZeroDivisionError: a bug"):
        cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"])
    assert not (out / "result.json").exists()


@needs_child
@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs the bpy module")
def test_real_blend_from_the_child_parent_never_loads_bpy(tmp_path):
    survey = _survey(tmp_path)
    out = tmp_path / "out"
    assert "bpy" not in sys.modules
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"]) == 0
    assert "bpy" not in sys.modules
    head = (out / "calibrated.blend").read_bytes()[:7]
    assert head == b"BLENDER" or head[:4] == b"\x28\xb5\x2f\xfd"  # plain or zstd-compressed


@needs_child
def test_no_fork_falls_back_to_this_process(tmp_path, monkeypatch):
    survey = _survey(tmp_path)
    seen = []

    def no_fork():
        raise OSError("Resource temporarily unavailable")

    def write(path):
        seen.append(os.getpid())
        path.write_bytes(b"BLENDER-fake")

    _fake_blend(monkeypatch, write)
    monkeypatch.setattr(os, "fork", no_fork)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--quiet"]) == 0
    assert seen == [os.getpid()] and (out / "calibrated.blend").is_file()


@pytest.mark.skipif(
    _CHILD or "bpy" not in sys.modules or not sys.platform.startswith("linux"),
    reason="the tests above run directly here",
)
def test_the_tests_above_in_a_fresh_interpreter():
    """Under tests/run_in_blender.py (how CI runs the suite) bpy is loaded in this process, so
    calibrate writes the .blend in place and the tests above skip: run them in a fresh interpreter
    of the same Python, where calibrate forks its child as it does for a user's command."""
    import pathlib
    import subprocess

    import domino_grid

    env = dict(os.environ, PYTHONPATH=str(pathlib.Path(domino_grid.__file__).resolve().parents[1]))
    env.pop("DOMINO_CORE_SHARE", None)  # every test above, whichever half of tools/test.sh runs this one
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__, "-k", "not fresh_interpreter"],
        cwd=pathlib.Path(__file__).resolve().parents[2],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    import re

    left_out = re.findall(r"(\d+) deselected", r.stdout)  # this test only (-k), never a share of the others
    assert r.returncode == 0 and " passed" in r.stdout and "skipped" not in r.stdout and left_out == ["1"], (
        r.stdout[-4000:] + r.stderr[-2000:]
    )
