"""Hostile inputs and careless use, as cases run on the real command line (subprocesses, real OS
errors: file-size limits, signals, closed pipes, special files; no mocks).

Shared by tests/core/test_hostile.py (every case must hold) and bench/hostile.py (the table of
cases against another checkout, e.g. main, side by side). A case is ``fn(ctx) -> (held, note)``.

The data folder (``ctx.data``) holds ``survey.json`` (photos in ``photos/``), ``survey_points.json``
(the same cameras with measured ``points_px``) and ``truth.json`` (core.sim.demo.write_photo_survey,
or the demo's output plus a points survey). Every case works on a fresh copy (``ctx.fresh()``).

Size: a catalogue of independent cases, one function each, sharing a few helpers; split by
topic it would scatter the helpers without a seam between the cases.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

CaseFn = Callable[["Ctx"], tuple[bool, str]]


@dataclasses.dataclass
class Ctx:
    """Where and how to run: the data folder, the code (a folder holding ``domino_grid``), a scratch."""

    data: Path
    code_parent: str | None = None  # put first on PYTHONPATH (None: the installed domino_grid)
    scratch: Path = dataclasses.field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="domino_hostile_")))
    python: str = sys.executable
    blend: bool = False  # cases that need bpy may run

    def fresh(self, name: str) -> Path:
        """A fresh copy of the data folder at ``scratch/name/d`` (the parent is the case's sandbox)."""
        box = self.scratch / name
        if box.exists():
            shutil.rmtree(box)
        box.mkdir(parents=True)
        shutil.copytree(self.data, box / "d", ignore=shutil.ignore_patterns("out", "calib*", "undistorted"))
        return box / "d"

    def env(self) -> dict:
        env = dict(os.environ)
        if self.code_parent:
            env["PYTHONPATH"] = self.code_parent + os.pathsep + env.get("PYTHONPATH", "")
        env.setdefault("PYTHONHASHSEED", "0")
        return env

    def run(self, argv, *, cwd=None, timeout=600, preexec=None, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(
            [self.python, "-m", "domino_grid", *map(str, argv)],
            cwd=cwd,
            env=self.env(),
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=preexec,
            **kw,
        )

    def popen(self, argv, *, cwd=None, **kw) -> subprocess.Popen:
        return subprocess.Popen(
            [self.python, "-m", "domino_grid", *map(str, argv)],
            cwd=cwd,
            env=self.env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **kw,
        )


# ----------------------------------------------------------------------------- helpers
def md5(p) -> str:
    return hashlib.md5(Path(p).read_bytes()).hexdigest()


def load(p) -> dict:
    return json.loads(Path(p).read_text())


def dump(d, p) -> Path:
    Path(p).write_text(json.dumps(d))
    return Path(p)


def tree(p: Path) -> set[str]:
    """Every file below ``p`` (relative paths)."""
    return {str(q.relative_to(p)) for q in Path(p).rglob("*")} if Path(p).exists() else set()


def traceback_in(proc) -> bool:
    return "Traceback (most recent call last)" in (proc.stderr or "")


def one_line(proc) -> bool:
    """stderr is one line (the refusal) and no traceback."""
    lines = [ln for ln in (proc.stderr or "").splitlines() if ln.strip() and not ln.startswith("[")]
    return len(lines) == 1 and not traceback_in(proc)


def first_err(proc) -> str:
    lines = [ln for ln in (proc.stderr or "").splitlines() if ln.strip() and not ln.startswith("[")]
    return (lines[0] if lines else "")[:150]


def note(proc, extra: str = "") -> str:
    s = f"exit {proc.returncode}"
    if traceback_in(proc):
        last = [ln for ln in proc.stderr.splitlines() if ln.strip()][-1]
        s += f", traceback ({last[:80]})"
    elif first_err(proc):
        s += f": {first_err(proc)}"
    return s + (f"; {extra}" if extra else "")


def exit2_one_line(proc, *must) -> tuple[bool, str]:
    ok = proc.returncode == 2 and one_line(proc) and all(m in proc.stderr for m in must)
    return ok, note(proc)


def cams_flag(ctx: Ctx) -> list[str]:
    return [] if ctx.blend else ["--no-blend"]


def truth_positions(d: Path) -> dict:
    t = load(d / "truth.json")["cameras"]
    return {n: np.array(c.get("position_m") or _centre(c)) for n, c in t.items()}


def _centre(c: dict) -> list[float]:
    R, t = np.array(c["R_cam_world"]), np.array(c["t_cam_world_m"])
    return (-R.T @ t).tolist()


def worst_centre_error_m(d: Path, result: Path) -> float:
    truth = truth_positions(d)
    r = load(result)
    errs = [
        float(np.linalg.norm(np.array(c["position_m"]) - truth[c["name"]]))
        for c in r["cameras"]
        if c["status"] == "ok" and c["name"] in truth
    ]
    return max(errs) if errs else float("inf")


# ----------------------------------------------------------------------------- 1. names
def _rename(d: Path, names: dict[int, str], src="survey.json", dst="evil.json") -> Path:
    s = load(d / src)
    for i, n in names.items():
        s["cameras"][i]["name"] = n
    return dump(s, d / dst)


def case_name_traversal(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("name_traversal")
    box = d.parent
    before = tree(box)
    md = md5(d / "photos" / "cam00.png") if (d / "photos" / "cam00.png").exists() else None
    s = _rename(d, {0: "../../../pwned", 1: "../../photos/cam00"})
    p = ctx.run(["calibrate", s, "--out", d / "calib", "--quiet", *cams_flag(ctx)])
    after = {f for f in tree(box) - before if not f.startswith("d/calib/") and f != "d/calib"}
    outside = sorted(after - {"d/evil.json"})
    pwned = Path(box.parent / "pwned.png").exists() or Path(box / "pwned.png").exists()
    intact = md is None or md5(d / "photos" / "cam00.png") == md
    ok = p.returncode in (0, 1) and not outside and not pwned and intact and not traceback_in(p)
    return ok, note(p, f"files outside --out: {outside[:3] or 'none'}; input photo intact: {intact}")


def case_name_absolute(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("name_absolute")
    target = ctx.scratch / "name_absolute_target"
    shutil.rmtree(target, ignore_errors=True)
    target.mkdir()
    s = _rename(d, {0: str(target / "abs"), 2: str(target / "x") + "/"})
    p = ctx.run(["calibrate", s, "--out", d / "calib", "--quiet", *cams_flag(ctx)])
    written = sorted(tree(target))
    return p.returncode in (0, 1) and not written and not traceback_in(p), note(p, f"written there: {written[:3]}")


def case_name_odd(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("name_odd")
    s = _rename(d, {0: "a/b/c", 1: "line\nbreak", 2: "x" * 300, 3: "CON"})
    p = ctx.run(["calibrate", s, "--out", d / "calib", "--quiet", *cams_flag(ctx)])
    und = d / "calib" / "undistorted"
    entries = sorted(os.listdir(und)) if und.is_dir() else []
    subdirs = [e for e in entries if (und / e).is_dir()]
    odd = [e for e in entries if "\n" in e or len(e.encode()) > 100 or e.split(".")[0].upper() == "CON"]
    r = load(d / "calib" / "result.json") if (d / "calib" / "result.json").exists() else {"cameras": []}
    n_ok = sum(c["status"] == "ok" for c in r["cameras"])
    ok = (
        p.returncode in (0, 1)
        and not traceback_in(p)
        and not subdirs
        and not odd
        and len(entries) == n_ok
        and all(c.get("undistorted_photo") for c in r["cameras"] if c["status"] == "ok")
    )
    return ok, note(p, f"undistorted/: {len(entries)} files for {n_ok} cameras, subfolders {subdirs}, odd {odd[:2]}")


def case_name_case_only(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("name_case")
    s = _rename(d, {0: "Cam", 1: "cam", 2: "CAM"})
    p = ctx.run(["calibrate", s, "--out", d / "calib", "--quiet", "--no-report", *cams_flag(ctx)])
    und = d / "calib" / "undistorted"
    files = {e.lower() for e in os.listdir(und)} if und.is_dir() else set()
    r = load(d / "calib" / "result.json") if (d / "calib" / "result.json").exists() else {"cameras": []}
    n_ok = sum(c["status"] == "ok" for c in r["cameras"])
    return p.returncode in (0, 1) and len(files) == n_ok, note(p, f"{len(files)} case-distinct files, {n_ok} ok")


# ----------------------------------------------------------------------------- 2. overwrite / mix
def case_findgrid_json_onto_image(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("fg_onto_image")
    img = next(iter(sorted((d / "photos").glob("*.png"))))
    m = md5(img)
    p = ctx.run(["find-grid", img, "--rows", 3, "--cols", 3, "--json", img])
    intact = md5(img) == m
    return intact and p.returncode == 2 and one_line(p), note(p, f"image intact: {intact}")


def case_export_onto_survey(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("export_onto_survey")
    m = md5(d / "survey.json")
    p = ctx.run(["calibrate", d / "survey.json", "--out", d / "calib", "--export-opencv", d / "survey.json", "--quiet"])
    intact = md5(d / "survey.json") == m
    return intact and p.returncode == 2 and one_line(p), note(p, f"survey intact: {intact}")


def case_export_colmap_over_photos(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("export_colmap_photos")
    img = next(iter(sorted((d / "photos").glob("*.png"))))
    target = d / "photos" / "cameras.txt"
    os.symlink(img, target)  # an export file name that is (a link to) an input photo
    m = md5(img)
    p = ctx.run(["calibrate", d / "survey.json", "--out", d / "calib", "--export-colmap", d / "photos", "--quiet"])
    intact = md5(img) == m
    return intact and p.returncode in (0, 2) and not traceback_in(p), note(p, f"photo intact: {intact}")


def case_two_surveys_same_stem(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("same_stem")
    s = load(d / "survey.json")
    for sub, cams in (("a", s["cameras"][:2]), ("b", s["cameras"][2:])):
        (d / sub).mkdir()
        shutil.copytree(d / "photos", d / sub / "photos")
        dump(dict(s, cameras=cams), d / sub / "survey.json")
    p = ctx.run(
        ["calibrate", d / "a" / "survey.json", d / "b" / "survey.json", "--out", d / "D", "--quiet", "--per-camera"]
        + cams_flag(ctx)
    )
    counts = sorted(len(load(r)["cameras"]) for r in (d / "D").glob("*/result.json"))
    want = sorted([2, len(s["cameras"]) - 2])
    return counts == want and not traceback_in(p), note(p, f"result.json camera counts {counts}, want {want}")


def _renamed_points_survey(d: Path, suffix: str) -> Path:
    s = load(d / "survey_points.json")
    for c in s["cameras"]:
        c["name"] += suffix
    return dump(s, d / f"points{suffix}.json")


def _one_run_in(out: Path) -> tuple[bool, str]:
    """The set in ``out`` is one run's: the undistorted photos are those of the result's cameras."""
    if not (out / "result.json").exists():
        return True, "no result"
    r = load(out / "result.json")
    names = {c["name"] for c in r["cameras"] if c["status"] == "ok"}
    und = {Path(f).stem for f in os.listdir(out / "undistorted")} if (out / "undistorted").is_dir() else set()
    stray = und - names
    return not stray, f"{len(stray)} undistorted photos of another run"


def case_concurrent_runs(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("concurrent")
    b_survey = _renamed_points_survey(d, "_b")
    a = ctx.popen(["calibrate", d / "survey.json", "--out", d / "D", "--quiet", *cams_flag(ctx)])
    t0 = time.time()
    while a.poll() is None and time.time() - t0 < 60:
        if (d / "D" / ".domino-lock").exists() or (d / "D" / "undistorted").exists():
            break
        time.sleep(0.05)
    time.sleep(0.5)
    b = ctx.run(["calibrate", b_survey, "--out", d / "D", "--quiet", *cams_flag(ctx)])
    a.communicate()
    one, why = _one_run_in(d / "D")
    refused = b.returncode == 2 and "in use" in b.stderr
    ok = a.returncode == 0 and (refused or b.returncode == 0) and one and not traceback_in(b)
    return ok, f"first exit {a.returncode}; second " + note(b, why)


def _mtime_ns(path: Path) -> int | None:
    """The file's modification time, or None when it is not there (also when it goes between two calls)."""
    try:
        return path.stat().st_mtime_ns
    except FileNotFoundError:
        return None


def _watch_and_signal(ctx: Ctx, argv, out: Path, sig, files=("result.json", "report.html")) -> int:
    """Run ``argv``; the moment any of ``files`` in ``out`` changes, send ``sig``. Returns the exit code."""
    stamp = {f: _mtime_ns(out / f) for f in files}
    q = subprocess.Popen(
        [ctx.python, "-m", "domino_grid", *map(str, argv)],
        env=ctx.env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    while q.poll() is None:
        now = {f: _mtime_ns(out / f) for f in files}
        if now != stamp:
            os.killpg(q.pid, sig)
            break
        time.sleep(0.002)
    return q.wait(timeout=600)


def _file_identity(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_ino, st.st_mtime_ns


def case_killed_run_keeps_previous_set(ctx: Ctx) -> tuple[bool, str]:
    """A run interrupted (Ctrl-C, SIGTERM) the moment its first output appears in --out, and at
    fixed moments: result.json and report.html stay of one run (both the previous ones, or both new),
    never a new result beside the previous report. A file of a new run is a new file (moved in from
    the staging folder, created while the previous one still existed): compared by inode, not by
    content (two runs a minute apart may write the same report byte for byte)."""
    d = ctx.fresh("killed")
    p0 = ctx.run(["calibrate", d / "survey_points.json", "--out", d / "D", "--quiet", "--no-blend"])
    files = ("result.json", "report.html")
    before = {f: _file_identity(d / "D" / f) for f in files if (d / "D" / f).exists()}
    verdicts = []
    argv = ["calibrate", d / "survey.json", "--out", d / "D", "--quiet", "--no-blend"]
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGINT):
        _watch_and_signal(ctx, argv, d / "D", sig)
        now = {f: _file_identity(d / "D" / f) for f in files if (d / "D" / f).exists()}
        changed = {f for f in files if now.get(f) != before.get(f)}
        verdicts.append(not changed or changed == set(files))
        before = now
    for delay in (1.0, 4.0):
        run_with_interrupt(ctx, argv, delay)
        now = {f: _file_identity(d / "D" / f) for f in files if (d / "D" / f).exists()}
        changed = {f for f in files if now.get(f) != before.get(f)}
        verdicts.append(not changed or changed == set(files))
        before = now
    return p0.returncode == 0 and all(verdicts), f"first exit {p0.returncode}; one set after each interrupt: {verdicts}"


def case_out_contains_inputs(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("own_undistorted")
    p0 = ctx.run(["calibrate", d / "survey.json", "--out", d / "D", "--quiet", "--no-blend", "--no-report"])
    s = load(d / "survey.json")
    name = s["cameras"][0]["name"]
    und = d / "D" / "undistorted" / f"{name}.png"
    s["cameras"][0]["image"] = os.path.relpath(und, d)
    dump(s, d / "again.json")
    m = md5(und) if und.exists() else None
    p = ctx.run(["calibrate", d / "again.json", "--out", d / "D", "--quiet", "--no-blend", "--no-report"])
    intact = m is not None and und.exists() and md5(und) == m
    return p0.returncode == 0 and intact and p.returncode == 2 and one_line(p), note(p, f"photo intact: {intact}")


# ----------------------------------------------------------------------------- 3. wrong cameras
def _scaled_focal(ctx: Ctx, factor: float, name: str) -> tuple[bool, str]:
    d = ctx.fresh(name)
    s = load(d / "survey.json")
    for c in s["cameras"]:
        c["focal_length_mm"] = c["focal_length_mm"] * factor
    dump(s, d / "f.json")
    p = ctx.run(["calibrate", d / "f.json", "--out", d / "o", "--quiet", "--no-blend", "--no-report"])
    err = worst_centre_error_m(d, d / "o" / "result.json") if (d / "o" / "result.json").exists() else float("inf")
    warned = "focal_length_mm" in p.stderr
    right = err < 0.5
    ok = (right or p.returncode != 0) and (warned or p.returncode != 0) and not traceback_in(p)
    return ok, note(p, f"worst centre error {err:.2f} m, warned: {warned}")


def case_focal_x10(ctx: Ctx):
    return _scaled_focal(ctx, 10.0, "f10")


def case_focal_x3(ctx: Ctx):
    return _scaled_focal(ctx, 3.0, "f3")


def case_points_rotated_180(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("rot180")
    s = load(d / "survey_points.json")
    c = s["cameras"][0]
    c["points_px"] = c["points_px"][::-1]  # row-major reversed = the grid turned 180 degrees
    dump(s, d / "r.json")
    p = ctx.run(["calibrate", d / "r.json", "--out", d / "o", "--quiet", "--no-blend", "--no-report", "--per-camera"])
    r = load(d / "o" / "result.json") if (d / "o" / "result.json").exists() else {"cameras": []}
    e = next((x for x in r["cameras"] if x["name"] == c["name"]), {})
    far = e.get("status") == "ok" and np.linalg.norm(np.array(e["position_m"]) - c["position_hint_m"]) > 1.0
    flagged = c["name"] in p.stderr and "position_hint_m" in p.stderr
    ok = (not far or flagged or p.returncode != 0) and not traceback_in(p)
    return ok, note(p, f"solved far from its hint: {far}, flagged: {flagged}")


def case_points_outside_frame(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("outside_frame")
    s = load(d / "survey_points.json")
    c = s["cameras"][0]
    c["points_px"] = [[u + 1000.0, v + 1000.0] for u, v in c["points_px"]]
    c["fit_principal_point"] = True
    dump(s, d / "o.json")
    res = []
    for mode in ([], ["--per-camera"]):
        p = ctx.run(["calibrate", d / "o.json", "--out", d / "o", "--quiet", "--no-blend", "--no-report", *mode])
        r = load(d / "o" / "result.json") if (d / "o" / "result.json").exists() else {"cameras": []}
        e = next((x for x in r["cameras"] if x["name"] == c["name"]), {})
        res.append((p, e.get("status")))
    ok = all(st != "ok" and p.returncode == 1 and not traceback_in(p) for p, st in res)
    return ok, "; ".join(f"{['joint', 'per-camera'][k]}: {note(p)} ({st})" for k, (p, st) in enumerate(res))


def _typo(ctx: Ctx, name: str, edit, must: str) -> tuple[bool, str]:
    d = ctx.fresh(name)
    s = load(d / "survey.json")
    edit(s)
    dump(s, d / "t.json")
    p = ctx.run(["calibrate", d / "t.json", "--out", d / "o", "--quiet", "--no-blend"])
    return exit2_one_line(p, must)


def case_typo_surveyed(ctx: Ctx):
    def edit(s):
        for pl in s["placements"]:
            if pl.get("surveyed"):
                pl["survyed"] = pl.pop("surveyed")

    return _typo(ctx, "typo_surveyed", edit, "did you mean 'surveyed'")


def case_typo_focal(ctx: Ctx):
    def edit(s):
        s["cameras"][2]["focal_lenght_mm"] = s["cameras"][2].pop("focal_length_mm")

    return _typo(ctx, "typo_focal", edit, "did you mean 'focal_length_mm'")


def case_sigma_flags(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("sigma")
    notes, ok = [], True
    for v in ("0", "nan", "1e-300", "-1", "inf"):
        t0 = time.time()
        p = ctx.run(["calibrate", d / "survey.json", "--out", d / "o", "--sigma-px", v, "--quiet", "--no-blend"])
        good = p.returncode == 2 and one_line(p) and not (d / "o" / "result.json").exists()
        ok &= good
        notes.append(f"{v}: exit {p.returncode} ({time.time() - t0:.1f} s)")
    return ok, ", ".join(notes)


# ----------------------------------------------------------------------------- 4. partial failures
def _memory_limit(nbytes: int):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_AS, (nbytes, nbytes))

    return set_limit


def _one_bad_camera(ctx: Ctx, name: str, edit, points: bool = False, preexec=None) -> tuple[bool, str]:
    d = ctx.fresh(name)
    s = load(d / ("survey_points.json" if points else "survey.json"))
    bad = edit(d, s)
    dump(s, d / "b.json")
    p = ctx.run(["calibrate", d / "b.json", "--out", d / "o", "--quiet", "--no-blend", "--no-report"], preexec=preexec)
    r = load(d / "o" / "result.json") if (d / "o" / "result.json").exists() else {"cameras": []}
    st = {c["name"]: c["status"] for c in r["cameras"]}
    others_ok = bool(st) and all(v == "ok" for k, v in st.items() if k != bad)
    ok = p.returncode == 1 and st.get(bad) == "failed" and others_ok and not traceback_in(p)
    return ok, note(p, f"{bad}: {st.get(bad)}, the others solved: {others_ok}")


def case_own_undistorted_photo(ctx: Ctx) -> tuple[bool, str]:
    def edit(d, s):
        p0 = ctx.run(["calibrate", d / "survey.json", "--out", d / "first", "--quiet", "--no-blend", "--no-report"])
        assert p0.returncode == 0, p0.stderr
        c = s["cameras"][1]
        c["image"] = f"first/undistorted/{s['cameras'][0]['name']}.png"  # another camera's undistorted photo
        return c["name"]

    return _one_bad_camera(ctx, "other_undistorted", edit)


def case_all_points_null(ctx: Ctx) -> tuple[bool, str]:
    def edit(d, s):
        c = s["cameras"][1]
        c["points_px"] = [None] * len(c["points_px"])
        return c["name"]

    return _one_bad_camera(ctx, "all_null", edit, points=True)


def case_truncated_photo(ctx: Ctx) -> tuple[bool, str]:
    def edit(d, s):
        c = s["cameras"][1]
        data = (d / c["image"]).read_bytes()
        (d / "photos" / "trunc.png").write_bytes(data[: len(data) // 3])
        c["image"] = "photos/trunc.png"
        return c["name"]

    return _one_bad_camera(ctx, "truncated", edit)


def _png_header(w: int, h: int) -> bytes:
    import struct
    import zlib

    def chunk(t, b):
        return struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 4096)) + chunk(b"IEND", b"")
    )


def case_huge_png_header(ctx: Ctx) -> tuple[bool, str]:
    def edit(d, s):
        c = s["cameras"][1]
        (d / "photos" / "huge.png").write_bytes(_png_header(100000, 100000))
        c["image"] = "photos/huge.png"
        return c["name"]

    return _one_bad_camera(ctx, "huge_header", edit)


def case_six_gb_photo(ctx: Ctx) -> tuple[bool, str]:
    def edit(d, s):
        c = s["cameras"][1]
        big = d / "photos" / "big.png"
        with open(big, "wb") as fh:
            fh.write(_png_header(640, 480))
            fh.truncate(6 * 1024**3)  # sparse: 6 GB declared, nothing on disk
        c["image"] = "photos/big.png"
        return c["name"]

    t0 = time.time()
    # a 4 GB address-space limit: a reader that reads the whole file fails instead of taking 6 GB
    ok, n = _one_bad_camera(ctx, "six_gb", edit, preexec=_memory_limit(4 << 30))
    return ok, n + f"; {time.time() - t0:.0f} s"


def case_absurd_dot(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("absurd_dot")
    s = load(d / "survey_points.json")
    c = s["cameras"][1]
    c["points_px"][4] = [1e6, -1e6]
    dump(s, d / "a.json")
    p = ctx.run(["calibrate", d / "a.json", "--out", d / "o", "--quiet", "--no-blend", "--no-report"])
    r = load(d / "o" / "result.json") if (d / "o" / "result.json").exists() else {"cameras": []}
    e = next((x for x in r["cameras"] if x["name"] == c["name"]), {})
    named = "1e+06" in p.stderr or "dropped" in p.stderr
    return e.get("status") == "ok" and named and not traceback_in(p), note(p, f"{c['name']}: {e.get('status')}")


# ----------------------------------------------------------------------------- 5. tracebacks / preflight
def case_out_unwritable(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("out_unwritable")
    notes, ok = [], True
    for out in ("/proc/domino_out", "/sys/domino_out", str(d / "survey.json" / "sub")):
        t0 = time.time()
        p = ctx.run(["calibrate", d / "survey.json", "--out", out, "--quiet", "--no-blend"])
        dt = time.time() - t0
        good = p.returncode == 2 and one_line(p)
        ok &= good
        notes.append(f"{out[-22:]}: exit {p.returncode} in {dt:.1f} s")
    return ok, "; ".join(notes)


def case_long_names(ctx: Ctx) -> tuple[bool, str]:
    """A 300-byte folder name, a path past Blender's 1024 bytes (with a .blend, when bpy is here)
    and one past PATH_MAX: one line, exit 2, before the work."""
    import importlib.util

    d = ctx.fresh("long_names")
    have_bpy = importlib.util.find_spec("bpy") is not None
    deep = d
    while len(str(deep)) < 1100:
        deep = deep / ("n" * 120)
    deeper = deep
    while len(str(deeper)) < 4200:
        deeper = deeper / ("m" * 200)
    notes, ok = [], True
    for out, flags, must_refuse in (
        (d / ("x" * 300), ["--no-blend"], True),
        (deep, [], have_bpy),
        (deeper, ["--no-blend"], True),
    ):
        t0 = time.time()
        p = ctx.run(["calibrate", d / "survey_points.json", "--out", out, "--quiet", "--no-report", *flags])
        dt = time.time() - t0
        good = (p.returncode == 2 and one_line(p) and dt < 30) if must_refuse else p.returncode == 0
        ok &= good and not traceback_in(p)
        notes.append(f"{len(str(out))}-char --out{' (.blend)' if not flags else ''}: exit {p.returncode} in {dt:.1f} s")
    return ok, "; ".join(notes)


def case_exports_bad_paths(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("exports")
    (d / "afile").write_text("x")
    (d / "adir").mkdir()
    notes, ok = [], True
    for flag, path in (
        ("--export-opencv", d / "adir"),
        ("--export-opencv", d / "afile" / "x.yaml"),
        ("--export-colmap", d / "afile"),
        ("--export-opencv", "/proc/x.yaml"),
    ):
        p = ctx.run(["calibrate", d / "survey.json", "--out", d / "o", flag, path, "--quiet", "--no-blend"])
        good = p.returncode == 2 and one_line(p) and not (d / "o" / "result.json").exists()
        ok &= good
        notes.append(f"{flag} {Path(path).name}: exit {p.returncode}{' traceback' if traceback_in(p) else ''}")
    return ok, "; ".join(notes)


def case_deep_json(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("deep_json")
    (d / "deep.json").write_text('{"format": "domino-survey/1", "cameras": ' + "[" * 100000 + "]" * 100000 + "}")
    p = ctx.run(["calibrate", d / "deep.json", "--out", d / "o"])
    q = ctx.run(["plan", d / "deep.json", "--out", d / "o"])
    ok = exit2_one_line(p)[0] and exit2_one_line(q)[0]
    return ok, f"calibrate {note(p)}; plan exit {q.returncode}"


def case_site_encodings(ctx: Ctx, site_json: str) -> tuple[bool, str]:
    d = ctx.fresh("site_enc")
    text = Path(site_json).read_text(encoding="utf-8").replace('"format"', '"name": "Caf\u00e9", "format"', 1)
    notes, ok = [], True
    for enc in ("utf-16", "latin-1", "utf-32"):
        (d / f"site_{enc}.json").write_bytes(text.encode(enc))
        p = ctx.run(["plan", d / f"site_{enc}.json", "--out", d / "o", "--no-crew-sheets", "--no-coverage"])
        good = p.returncode == 2 and one_line(p) and "UTF-8" in p.stderr
        ok &= good
        notes.append(f"{enc}: {note(p)[:60]}")
    return ok, "; ".join(notes)


def case_duplicate_keys(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("dup_keys")
    text = (d / "survey.json").read_text()
    text = text.replace('"step":', '"step": 99, "step":', 1)
    (d / "dup.json").write_text(text)
    p = ctx.run(["calibrate", d / "dup.json", "--out", d / "o", "--quiet", "--no-blend"])
    return exit2_one_line(p, "step")


def case_plan_resolution(ctx: Ctx, site_json: str) -> tuple[bool, str]:
    d = ctx.fresh("plan_res")
    notes, ok = [], True
    for v in ("inf", "nan", "0", "-1", "1e-9"):
        t0 = time.time()
        p = ctx.run(["plan", site_json, "--out", d / "o", "--resolution", v, "--no-crew-sheets"])
        dt = time.time() - t0
        good = p.returncode == 2 and one_line(p) and dt < 60
        ok &= good
        notes.append(f"{v}: exit {p.returncode} in {dt:.0f} s")
    return ok, ", ".join(notes)


def _fsize_limit(nbytes: int):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return set_limit


def case_disk_full_calibrate(ctx: Ctx) -> tuple[bool, str]:
    """A file-size limit (RLIMIT_FSIZE: a real EFBIG from the OS) below the undistorted photos' size."""
    d = ctx.fresh("disk_full")
    p0 = ctx.run(["calibrate", d / "survey_points.json", "--out", d / "D", "--quiet", "--no-blend"])
    before = {f: md5(d / "D" / f) for f in ("result.json", "report.html")}
    p = ctx.run(["calibrate", d / "survey.json", "--out", d / "D", "--quiet"], preexec=_fsize_limit(200_000))
    now = {f: md5(d / "D" / f) for f in ("result.json", "report.html") if (d / "D" / f).exists()}
    leftovers = [f for f in os.listdir(d / "D") if f.startswith(".domino-staging")]
    ok = p0.returncode == 0 and p.returncode == 1 and one_line(p) and now == before and not leftovers
    return ok, note(p, f"previous set intact: {now == before}, staging left: {leftovers}")


def case_disk_full_plan(ctx: Ctx, site_json: str) -> tuple[bool, str]:
    d = ctx.fresh("disk_full_plan")
    p = ctx.run(["plan", site_json, "--out", d / "P"], preexec=_fsize_limit(60_000))
    left = sorted(os.listdir(d / "P")) if (d / "P").exists() else []
    partial = [f for f in left if not f.startswith(".domino")]
    return p.returncode == 1 and one_line(p) and not partial, note(p, f"left in --out: {partial[:4]}")


# ----------------------------------------------------------------------------- 6. the process
def run_with_interrupt(ctx: Ctx, argv, delay_s: float, sig=signal.SIGINT):
    """Start the command in its own process group, send ``sig`` after ``delay_s`` (when still
    running); returns (returncode, stderr, sent)."""
    q = subprocess.Popen(
        [ctx.python, "-m", "domino_grid", *map(str, argv)],
        env=ctx.env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(delay_s)
    sent = q.poll() is None
    if sent:
        os.killpg(q.pid, sig)
    out, err = q.communicate(timeout=600)
    if "cameras calibrated" in out and q.returncode == 0:
        sent = False  # it had finished and reported before the signal came
    return q.returncode, err, sent


def interrupt_ok(code: int, err: str, sent: bool) -> bool:
    """Held: interrupted runs exit 130 (143 for SIGTERM) with one line and no traceback; runs that
    finished (and printed their summary) before the signal exit 0."""
    if not sent:
        return code == 0
    return code in (130, 143) and ("interrupted" in err or "terminated" in err) and "Traceback" not in err


def case_ctrl_c(ctx: Ctx, fractions=(0.1, 0.5, 0.9)) -> tuple[bool, str]:
    d = ctx.fresh("ctrl_c")
    argv = ["calibrate", d / "survey.json", "--out", d / "C", "--quiet"]
    t0 = time.time()
    full = ctx.run(argv)
    dur = time.time() - t0
    res = []
    for f in fractions:
        code, err, sent = run_with_interrupt(ctx, argv, f * dur)
        res.append((f, code, interrupt_ok(code, err, sent)))
    left = [x for x in os.listdir(d / "C") if x.startswith(".domino-staging")] if (d / "C").exists() else []
    ok = full.returncode == 0 and all(r[2] for r in res) and not left
    return ok, f"run {dur:.1f} s; " + ", ".join(f"{f:.0%}: exit {c}" for f, c, _ in res)


def case_closed_stderr(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("closed_pipe")
    env = ctx.env()
    cmd = f"{ctx.python} -m domino_grid calibrate {d / 'survey.json'} --out {d / 'bp'} --no-blend 2>&1 | head -1"
    p = subprocess.run(["bash", "-c", cmd], env=env, capture_output=True, text=True, timeout=600)
    ok = (d / "bp" / "result.json").exists() and (d / "bp" / "report.html").exists()
    return ok, f"first line {p.stdout.strip()[:60]!r}; result.json written: {ok}"


def case_sigterm(ctx: Ctx) -> tuple[bool, str]:
    d = ctx.fresh("sigterm")
    code, err, sent = run_with_interrupt(
        ctx, ["calibrate", d / "survey.json", "--out", d / "T", "--quiet"], 2.0, signal.SIGTERM
    )
    left = [x for x in os.listdir(d / "T") if x.startswith(".domino-staging")] if (d / "T").exists() else []
    ok = (not sent and code == 0) or (code == 143 and "Traceback" not in err and not left)
    return ok, f"exit {code}, staging left {left}"


# ----------------------------------------------------------------------------- the table
def cases(site_json: str) -> list[tuple[str, str, CaseFn]]:
    """(id, class, function) of every case."""
    return [
        ("name-traversal", "1 names", case_name_traversal),
        ("name-absolute", "1 names", case_name_absolute),
        ("name-odd", "1 names", case_name_odd),
        ("name-case", "1 names", case_name_case_only),
        ("findgrid-json-onto-image", "2 overwrite", case_findgrid_json_onto_image),
        ("export-onto-survey", "2 overwrite", case_export_onto_survey),
        ("export-colmap-onto-photo", "2 overwrite", case_export_colmap_over_photos),
        ("same-stem-surveys", "2 overwrite", case_two_surveys_same_stem),
        ("concurrent-runs", "2 mix", case_concurrent_runs),
        ("killed-run", "2 mix", case_killed_run_keeps_previous_set),
        ("input-in-out-set", "2 overwrite", case_out_contains_inputs),
        ("focal-x10", "3 wrong camera", case_focal_x10),
        ("focal-x3", "3 wrong camera", case_focal_x3),
        ("points-rotated-180", "3 wrong camera", case_points_rotated_180),
        ("points-outside-frame", "3 wrong camera", case_points_outside_frame),
        ("typo-survyed", "3 wrong camera", case_typo_surveyed),
        ("typo-focal_lenght_mm", "3 wrong camera", case_typo_focal),
        ("sigma-px-flags", "3 wrong camera", case_sigma_flags),
        ("other-undistorted-photo", "4 partial", case_own_undistorted_photo),
        ("all-points-null", "4 partial", case_all_points_null),
        ("truncated-photo", "4 partial", case_truncated_photo),
        ("absurd-dot", "4 partial", case_absurd_dot),
        ("huge-png-header", "5 traceback", case_huge_png_header),
        ("6gb-photo", "5 traceback", case_six_gb_photo),
        ("out-unwritable", "5 traceback", case_out_unwritable),
        ("long-names", "5 traceback", case_long_names),
        ("export-bad-paths", "5 traceback", case_exports_bad_paths),
        ("json-100000-deep", "5 traceback", case_deep_json),
        ("site-utf16-latin1", "5 traceback", lambda ctx: case_site_encodings(ctx, site_json)),
        ("duplicate-keys", "4 readers", case_duplicate_keys),
        ("plan-resolution", "5 traceback", lambda ctx: case_plan_resolution(ctx, site_json)),
        ("disk-full-calibrate", "5 disk full", case_disk_full_calibrate),
        ("disk-full-plan", "5 disk full", lambda ctx: case_disk_full_plan(ctx, site_json)),
        ("ctrl-c", "6 process", case_ctrl_c),
        ("closed-stderr", "6 process", case_closed_stderr),
        ("sigterm", "6 process", case_sigterm),
    ]
