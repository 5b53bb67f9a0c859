"""Build the Domino Grid extension zips into dist/ with Blender's own blender_ext.py.

1. Download the bundled wheels (opencv-python-headless, scipy; never numpy) pinned in
   requirements/constraints.txt for every platform and Blender Python (3.11, 3.13) into
   wheels/ (ignored by git; skipped when already there).
2. Check that blender_manifest.toml lists exactly those wheels as a TOP-LEVEL key (a
   ``wheels`` written after a [table] silently becomes ``build.wheels``); ``--update-manifest``
   rewrites the block.
3. ``blender_ext.py validate .``, ``build --split-platforms``, then validate every zip.

Run with the .venv Python (Python >= 3.11 for tomllib): ``.venv/bin/python tools/build_extension.py``.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WHEELS = ROOT / "wheels"
DIST = ROOT / "dist"
MANIFEST = ROOT / "blender_manifest.toml"
CONSTRAINTS = ROOT / "requirements" / "constraints.txt"

#: Blender platform -> pip platform tag. macOS tags name the newest OS accepted (older tags
#: silently give older opencv; see docs/blender_toolchain notes).
PLATFORMS = {"linux-x64": "manylinux_2_28_x86_64", "windows-x64": "win_amd64", "macos-arm64": "macosx_15_0_arm64"}
#: Pythons of the supported Blender releases: 4.2 LTS .. 5.1 use 3.11, 5.2 LTS uses 3.13.
PYTHONS = ("3.11", "3.13")
BUNDLED = ("opencv-python-headless", "scipy")


def pinned_version(package: str, python: str) -> str:
    """The version pinned for ``package`` under ``python`` (evaluating python_version markers)."""
    major, minor = map(int, python.split("."))
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        req, _, marker = line.partition(";")
        name, _, version = req.strip().partition("==")
        if name.strip().lower() != package:
            continue
        marker = marker.strip()
        if marker:
            m = re.fullmatch(r'python_version\s*(>=|<|==|<=|>)\s*"(\d+)\.(\d+)"', marker)
            if not m:
                raise SystemExit(f"{CONSTRAINTS}: cannot read marker {marker!r}")
            op, a, b = m.group(1), int(m.group(2)), int(m.group(3))
            ok = {
                ">=": (major, minor) >= (a, b),
                "<": (major, minor) < (a, b),
                "==": (major, minor) == (a, b),
                "<=": (major, minor) <= (a, b),
                ">": (major, minor) > (a, b),
            }[op]
            if not ok:
                continue
        return version.strip()
    raise SystemExit(f"{CONSTRAINTS}: no pin for {package} on Python {python}")


def download_wheels(pip: list[str]) -> list[Path]:
    """Download (if missing) every bundled wheel; returns their paths, sorted."""
    WHEELS.mkdir(exist_ok=True)
    for py in PYTHONS:
        for plat_tag in PLATFORMS.values():
            specs = [f"{p}=={pinned_version(p, py)}" for p in BUNDLED]
            have = all(_find_wheel(spec, py, plat_tag) for spec in specs)
            if have:
                continue
            subprocess.run(
                [
                    *pip,
                    "download",
                    "-q",
                    "--disable-pip-version-check",
                    "--no-deps",
                    "--only-binary=:all:",
                    "--implementation",
                    "cp",
                    "--python-version",
                    py,
                    "--platform",
                    plat_tag,
                    "-d",
                    str(WHEELS),
                    *specs,
                ],
                check=True,
            )
    wanted = set()
    for py in PYTHONS:
        for plat_tag in PLATFORMS.values():
            for p in BUNDLED:
                w = _find_wheel(f"{p}=={pinned_version(p, py)}", py, plat_tag)
                if not w:
                    raise SystemExit(f"wheel for {p} (Python {py}, {plat_tag}) missing after download")
                wanted.add(w)
    return sorted(wanted)


def _find_wheel(spec: str, py: str, plat_tag: str) -> Path | None:
    name, version = spec.split("==")
    stem = name.replace("-", "_")
    cp = "cp" + py.replace(".", "")
    plat_key = plat_tag.split("_")[0]  # manylinux / win / macosx
    for w in sorted(WHEELS.glob(f"{stem}-{version}-*.whl")):
        tags = w.name[:-4].split("-")
        pytag, abitag, plat = tags[2], tags[3], tags[4]
        if not (pytag == cp or abitag == "abi3"):
            continue
        if plat_key == "macosx" and "arm64" in plat and plat.startswith("macosx"):
            return w
        if plat_key == "manylinux" and "manylinux" in plat and "x86_64" in plat:
            return w
        if plat_key == "win" and plat == "win_amd64":
            return w
    return None


def manifest_wheels_block(wheels: list[Path]) -> str:
    lines = ["wheels = ["] + [f'  "./wheels/{w.name}",' for w in wheels] + ["]"]
    return "\n".join(lines)


def check_manifest(wheels: list[Path], update: bool) -> None:
    text = MANIFEST.read_text()
    data = tomllib.loads(text)
    listed = sorted(data.get("wheels", []))
    expected = sorted(f"./wheels/{w.name}" for w in wheels)
    if listed == expected:
        return
    if not update:
        raise SystemExit(
            f"{MANIFEST.name}: top-level 'wheels' does not list the pinned wheels; "
            f"run tools/build_extension.py --update-manifest\n  listed:   {listed}\n  expected: {expected}"
        )
    block = manifest_wheels_block(wheels)
    if re.search(r"(?ms)^wheels = \[.*?^\]", text):
        text = re.sub(r"(?ms)^wheels = \[.*?^\]", block, text)
    else:
        i = text.index("\n[")
        text = text[:i] + "\n" + block + "\n" + text[i:]
    MANIFEST.write_text(text)
    if sorted(tomllib.loads(text).get("wheels", [])) != expected:
        raise SystemExit("manifest update failed: wheels is not a top-level key")


def blender_ext_script() -> Path:
    d = os.path.dirname(importlib.util.find_spec("bpy").origin)
    hits = glob.glob(os.path.join(d, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
    if not hits:
        raise SystemExit("blender_ext.py not found in the bpy wheel")
    return Path(hits[0])


def _run(cmd: list[str]) -> None:
    """Run quietly; on failure show the tool's own output and stop."""
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[1:3])} failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}")


def build(python: str = sys.executable) -> list[Path]:
    script = blender_ext_script()
    tags = script.parent.parent.parent.parent / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    _run([python, str(script), "validate", str(ROOT)])
    DIST.mkdir(exist_ok=True)
    for old in DIST.glob("domino_grid-*.zip"):
        old.unlink()
    cmd = [python, str(script), "build", "--source-dir", str(ROOT), "--output-dir", str(DIST), "--split-platforms"]
    if tags.exists():
        cmd += ["--valid-tags", str(tags)]
    _run(cmd)
    zips = sorted(DIST.glob("domino_grid-*.zip"))
    if len(zips) != len(PLATFORMS):
        raise SystemExit(f"expected {len(PLATFORMS)} zips in dist/, got {[z.name for z in zips]}")
    for z in zips:
        _run([python, str(script), "validate", str(z)])
    return zips


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--update-manifest", action="store_true", help="rewrite the manifest's wheels list")
    ap.add_argument("--no-build", action="store_true", help="only fetch wheels and check the manifest")
    args = ap.parse_args(argv)
    wheels = download_wheels([sys.executable, "-m", "pip"])
    check_manifest(wheels, args.update_manifest)
    if args.no_build:
        return 0
    for z in build():
        print(f"{z.relative_to(ROOT)}  {z.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
