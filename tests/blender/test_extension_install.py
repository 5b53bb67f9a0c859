"""The built linux-x64 zip installs, enables and brings working cv2 / scipy wheels, in a venv
that has no cv2 or scipy of its own (what a user's Blender install does)."""

import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BARE = ROOT / (".venv-bare" if sys.version_info[:2] >= (3, 12) else ".venv-bare-4.2")


def _linux_zip() -> pathlib.Path:
    zips = sorted((ROOT / "dist").glob("domino_grid-*-linux_x64.zip"))
    if not zips:
        subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py")], check=True)
        zips = sorted((ROOT / "dist").glob("domino_grid-*-linux_x64.zip"))
    return zips[-1]


def test_manifest_wheels_are_top_level_and_pinned():
    import tomllib

    data = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    wheels = data["wheels"]
    assert "wheels" not in data.get("build", {})
    assert not any("numpy" in w for w in wheels)
    for plat in ("manylinux", "win_amd64", "macosx"):
        for py in ("cp311", "cp313"):
            assert any("scipy" in w and plat in w and py in w for w in wheels), (plat, py)
        assert any("opencv_python_headless" in w and plat in w for w in wheels), plat
    sys.path.insert(0, str(ROOT / "tools"))
    import build_extension

    for w in wheels:
        name = w.split("/")[-1]
        pkg, version = name.split("-")[0], name.split("-")[1]
        py = "3.11" if "cp311" in name else "3.13"
        assert version == build_extension.pinned_version(pkg.replace("_", "-"), py), name


def test_linux_zip_installs_and_imports_bundled_wheels(tmp_path):
    if not (BARE / "bin" / "python").exists():
        pytest.fail(f"{BARE.name} is missing: run tools/setup_env.sh")
    zip_path = _linux_zip()
    proc = subprocess.run(
        [
            str(BARE / "bin" / "python"),
            str(ROOT / "tests" / "blender" / "install_check.py"),
            str(zip_path),
            str(tmp_path / "user"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    assert proc.returncode == 0 and line, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(line[len("RESULT ") :])
    assert out["cv2_before_install"] is False and out["scipy_before_install"] is False
    assert out["enabled"], out
    assert out["from_extension"], out
    assert out["cv2_ok"] and out["scipy_ok"], out
    assert out["cli_help"] == 0 and out["domino_ops"], out
    expected_scipy = "1.17.1" if tuple(out["python"]) < (3, 12) else "1.18.1"
    assert out["cv2_version"].startswith("5.1.0") and out["scipy_version"] == expected_scipy, out
