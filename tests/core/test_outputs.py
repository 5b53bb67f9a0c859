"""Run outputs (core.io.outputs), safe names (core.io.names) and photo headers (core.io.images):
a run's set replaces the previous one whole, a killed commit is completed by the next run, a second
run is refused, outputs never land on inputs, any name is a safe file name, a photo's header is
checked before it is decoded."""

import json
import os
import struct
import zlib

import cv2
import numpy as np
import pytest

from domino_grid.core.errors import InputError
from domino_grid.core.io import outputs
from domino_grid.core.io.images import ImageError, encode_png, image_header, load_image, write_png
from domino_grid.core.io.names import FileNames, safe_file_stem
from domino_grid.core.io.outputs import MANIFEST, RunOutputs, check_no_overlap, check_output_dir


def _run(out, files: dict, *, known=("result.json", "report.html", "undistorted"), kind="calibrate"):
    with RunOutputs(out, kind=kind, command="test", known=known) as ro:
        for name, text in files.items():
            p = ro.staging / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
        ro.commit()
    return ro


def test_a_run_replaces_the_previous_set_whole(tmp_path):
    out = tmp_path / "D"
    _run(out, {"result.json": "1", "report.html": "1", "undistorted/a.png": "1", "extra.txt": "1"})
    (out / "user_notes.txt").write_text("mine")
    _run(out, {"result.json": "2", "undistorted/b.png": "2"})
    assert (out / "result.json").read_text() == "2"
    assert not (out / "report.html").exists()  # the previous run's report does not stay beside the new result
    assert sorted(os.listdir(out / "undistorted")) == ["b.png"]
    assert not (out / "extra.txt").exists()  # named by the previous manifest
    assert (out / "user_notes.txt").read_text() == "mine"  # not ours: untouched
    m = json.loads((out / MANIFEST).read_text())
    assert m["files"] == ["result.json", "undistorted"] and m["kind"] == "calibrate"
    assert not [f for f in os.listdir(out) if f.startswith(".domino")]


def test_another_commands_files_stay(tmp_path):
    out = tmp_path / "D"
    _run(out, {"photos/a.png": "p", "survey.json": "s"}, known=("photos", "survey.json"), kind="demo")
    _run(out, {"result.json": "r"})
    assert (out / "photos" / "a.png").exists() and (out / "survey.json").exists()


def test_failed_run_keeps_the_previous_set(tmp_path):
    out = tmp_path / "D"
    _run(out, {"result.json": "1", "report.html": "1"})
    with pytest.raises(RuntimeError):
        with RunOutputs(out, kind="calibrate", command="test", known=("result.json",)) as ro:
            (ro.staging / "result.json").write_text("2")
            raise RuntimeError("solver blew up")
    assert (out / "result.json").read_text() == "1" and (out / "report.html").read_text() == "1"
    assert not [f for f in os.listdir(out) if f.startswith(".domino-staging")]


def test_disk_full_is_an_output_error_naming_the_final_path(tmp_path):
    from domino_grid.core.errors import OutputError

    out = tmp_path / "D"
    with pytest.raises(OutputError, match=r"cannot write .*D/result.json: the disk is full; nothing of this run"):
        with RunOutputs(out, kind="calibrate", command="test") as ro:
            raise OSError(28, "No space left on device", str(ro.staging / "result.json"))


def test_second_run_is_refused_naming_the_first(tmp_path):
    out = tmp_path / "D"
    with RunOutputs(out, kind="calibrate", command="domino calibrate first.json --out D"):
        with pytest.raises(InputError, match=r"in use by another run \(pid \d+ .*first.json"):
            RunOutputs(out, kind="calibrate", command="second").open()
    _run(out, {"result.json": "ok"})  # released


def test_killed_commit_is_completed_by_the_next_run(tmp_path):
    out = tmp_path / "D"
    _run(out, {"result.json": "1", "report.html": "1"})
    # a commit killed half way: journal written, result moved in, report still staged
    staging = out / ".domino-staging-x"
    old = out / ".domino-old-x"
    staging.mkdir()
    old.mkdir()
    (staging / "report.html").write_text("2")
    (staging / MANIFEST).write_text(json.dumps({"format": "domino-manifest/1", "kind": "calibrate", "files": []}))
    (staging / outputs.COMMIT_MARK).write_text(
        json.dumps({"displace": ["report.html", "result.json"], "new": ["report.html", "result.json"]})
    )
    os.rename(out / "result.json", old / "result.json")
    (out / "result.json").write_text("2")
    assert outputs.recover(out)
    assert (out / "result.json").read_text() == "2" and (out / "report.html").read_text() == "2"
    assert not [f for f in os.listdir(out) if f.startswith(".domino")]


def test_unjournaled_staging_is_removed(tmp_path):
    out = tmp_path / "D"
    _run(out, {"result.json": "1"})
    (out / ".domino-staging-y").mkdir()
    (out / ".domino-staging-y" / "result.json").write_text("half")
    outputs.recover(out)
    assert (out / "result.json").read_text() == "1" and not (out / ".domino-staging-y").exists()


def test_no_output_over_an_input(tmp_path):
    photo = tmp_path / "p.png"
    photo.write_bytes(b"x")
    link = tmp_path / "hard.png"
    os.link(photo, link)
    with pytest.raises(InputError, match="inputs are never overwritten"):
        check_no_overlap([("photo of cam00", str(photo))], [("--json", str(link), False)])
    inside = tmp_path / "D" / "undistorted"
    inside.mkdir(parents=True)
    (inside / "cam00.png").write_bytes(b"y")
    with pytest.raises(InputError, match="lies inside"):
        check_no_overlap([("photo of cam00", str(inside / "cam00.png"))], [("undistorted", str(inside), True)])
    check_no_overlap([("photo", str(photo))], [("result", str(tmp_path / "D" / "result.json"), False)])


@pytest.mark.parametrize(
    "path,hint",
    [("x" * 300, "255"), ("/proc/domino_test", "cannot write"), ("/dev/null/x", "not a folder")],
)
def test_output_folder_preflight(tmp_path, path, hint):
    p = path if path.startswith("/") else str(tmp_path / path)
    with pytest.raises(InputError, match=hint):
        check_output_dir(p)
        outputs._try_write(outputs._first_existing(outputs.Path(p)), "--out", p)


def test_blender_path_limit_only_with_a_blend(tmp_path):
    deep = tmp_path
    while len(str(deep)) < 900:
        deep = deep / ("d" * 100)
    with pytest.raises(InputError, match="Blender"):
        check_output_dir(deep, blend=True)
    assert check_output_dir(deep, blend=False)


# ----------------------------------------------------------------------------- names
@pytest.mark.parametrize(
    "name,stem",
    [
        ("cam00", "cam00"),
        ("../../../pwned", "pwned"),
        ("/etc/passwd", "etc_passwd"),
        ("a\\b:c", "a_b_c"),
        ("line\nbreak\x00", "line_break"),
        ("CON", "_CON"),
        ("nul.txt", "_nul.txt"),
        ("COM1", "_COM1"),
        (".", "unnamed"),
        ("..", "unnamed"),
        ("café", "cafe"),
        (" trail. ", "trail"),
    ],
)
def test_safe_file_stem(name, stem):
    assert safe_file_stem(name) == stem


def test_long_names_stay_apart_and_case_collisions_get_suffixes():
    a, b = "x" * 300 + "a", "x" * 300 + "b"
    sa, sb = safe_file_stem(a), safe_file_stem(b)
    assert len(sa) <= 64 and len(sb) <= 64 and sa != sb
    names = FileNames()
    assert [names.stem(n) for n in ("cam", "CAM", "Cam", "cam")] == ["cam", "CAM_2", "Cam_3", "cam"]
    fresh = FileNames(reserved=("result.json",))
    assert fresh.new("survey") == "survey" and fresh.new("survey") == "survey_2"


# ----------------------------------------------------------------------------- photos
def _png_header(w, h) -> bytes:
    def chunk(t, b):
        return struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b))

    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) + chunk(b"IEND", b"")


@pytest.mark.parametrize("ext", [".png", ".jpg", ".tif", ".bmp", ".pgm", ".webp"])
def test_header_sizes_of_every_format(tmp_path, ext):
    img = (np.random.default_rng(0).random((37, 53)) * 255).astype(np.uint8)
    p = str(tmp_path / f"a{ext}")
    assert cv2.imwrite(p, img)
    assert image_header(p)[1:] == (53, 37)
    assert load_image(p, expected_size_wh=(53, 37)).shape[:2] == (37, 53)
    with pytest.raises(ImageError, match="image_size_px says 640x480"):
        load_image(p, expected_size_wh=(640, 480))


def test_huge_header_refused_before_decoding(tmp_path):
    p = tmp_path / "huge.png"
    p.write_bytes(_png_header(100000, 100000))
    with pytest.raises(ImageError, match="declares 100000 x 100000 px"):
        load_image(p)


def test_big_file_refused_without_reading(tmp_path):
    p = tmp_path / "big.png"
    with open(p, "wb") as fh:
        fh.write(_png_header(64, 48))
        fh.truncate(3 << 30)
    with pytest.raises(ImageError, match="far larger than any photo"):
        load_image(p)


def test_special_files_and_unknown_formats(tmp_path):
    fifo = tmp_path / "f.png"
    os.mkfifo(fifo)
    with pytest.raises(ImageError, match="pipe"):
        load_image(fifo)
    with pytest.raises(ImageError, match="device"):
        load_image("/dev/zero")
    gif = tmp_path / "a.gif"
    gif.write_bytes(b"GIF89a" + b"\0" * 20)
    with pytest.raises(ImageError, match="not a PNG, JPEG"):
        load_image(gif)
    trunc = tmp_path / "t.png"
    ok, buf = cv2.imencode(".png", (np.random.default_rng(1).random((40, 40)) * 255).astype(np.uint8))
    trunc.write_bytes(buf.tobytes()[:200])
    with pytest.raises(ImageError, match="cannot decode"):
        load_image(trunc)


def test_the_one_png_writer_round_trips_and_never_leaves_a_partial_file(tmp_path):
    img = (np.arange(48 * 64, dtype=np.uint32).reshape(48, 64) % 65536).astype(np.uint16)  # 16 bit kept
    path = write_png(tmp_path / "sub" / "a.png", img)
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), img)
    with pytest.raises(ValueError, match="cannot encode .*b.png as PNG"):
        write_png(tmp_path / "b.png", np.zeros((4, 4, 7), np.uint8))  # 7 channels: OpenCV refuses
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sub"]  # nothing half-written
    assert encode_png(np.zeros((2, 2), np.uint8))[:8] == b"\x89PNG\r\n\x1a\n"
