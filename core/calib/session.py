"""A calibration run prepared by an editor (the Blender panel): the photos checked one by one, the
survey written where the run's outputs go, and what changed since the previous run.

The panel builds a ``domino-survey/1`` dict from its scene (bridge/scene_survey.py) with absolute
photo paths. :func:`assemble_survey` leaves out every photo entry whose photo cannot be used
(missing, unreadable, of another size than the camera's), each named with the reason, writes the
rest as ``survey.json`` (photo paths relative to the folder it ends up in, so the folder can be
moved) and reads that file back exactly as ``calibrate SURVEY.json`` does: the run the panel makes
and ``calibrate`` on the file it wrote solve the same survey. The file may be written into a
staging folder (core.io.outputs.RunOutputs) and moved into its folder later: its photo paths are
relative to the final folder, never to the staging one. :func:`photo_digest` tells a re-shot photo (what changed in
the cameras is core.report.verdict.compare_with_previous). :func:`find_photo_grids` is the panel's *Find Grid*:
the grid finder on each photo entry's photo exactly as ``calibrate`` runs it on the survey.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DominoError, InputError
from ..io.survey import SURVEY_FORMAT, Survey, parse_survey, read_json, write_json

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ..hints import PathLike
    from ..progress import ProgressFn


@dataclass(frozen=True)
class LeftOut:
    """A photo entry left out of the run: ``kind`` is "missing", "unreadable" or "size"."""

    name: str
    kind: str
    reason: str


def photo_problem(path: str, image_size_wh: tuple[int, int]) -> LeftOut | None:
    """Why the photo at ``path`` cannot serve a camera of ``image_size_wh`` (None: it can).

    Args:
        path: absolute path of the photo.
        image_size_wh: (width, height) in pixels the camera's survey entry declares.
    """
    from ..detect.grid_finder import load_image

    if not os.path.isfile(path):
        return LeftOut("", "missing", f"photo not found ({path})")
    try:
        img = load_image(path)
    except InputError as exc:
        return LeftOut("", "unreadable", f"photo unreadable ({exc})")
    h, w = img.shape[:2]
    if (w, h) != tuple(int(v) for v in image_size_wh):
        return LeftOut(
            "",
            "size",
            f"photo is {w}x{h} px but the camera is {image_size_wh[0]}x{image_size_wh[1]} px "
            f"({os.path.basename(path)})",
        )
    return None


def assemble_survey(
    survey_dict: dict,
    out_path: PathLike,
    *,
    final_folder: PathLike | None = None,
    progress: ProgressFn | None = None,
) -> tuple[Survey, tuple[LeftOut, ...]]:
    """Leave out the photo entries whose photo cannot be used, write the rest to ``out_path`` and load it.

    Args:
        survey_dict: a ``domino-survey/1`` dict; ``cameras[i].image`` absolute paths (entries with
            ``points_px`` are kept as they are).
        out_path: the survey file to write (atomically).
        final_folder: the folder the file is moved into once the run's outputs are committed (default:
            its own folder). Photo paths in it are relative to that folder where they can be (another
            drive: absolute), and it is read back as the file there would be.
        progress: optional ``progress(done, total, message)``.

    Returns:
        (the survey as ``load_survey(final_folder / out_path.name)`` reads it, the entries left out with
        their reasons).

    Raises:
        InputError: no photo entry is left, or the written file does not validate.
    """
    out_path = Path(out_path).resolve()
    folder = out_path.parent if final_folder is None else Path(final_folder).resolve()
    kept, left = [], []
    cams = list(survey_dict.get("cameras") or [])
    for i, c in enumerate(cams):
        if progress is not None:
            progress(i, len(cams), f"checking the photo of {c.get('name')}")
        image = c.get("image")
        if image is not None:
            problem = photo_problem(str(image), c.get("image_size_px") or (0, 0))
            if problem is not None:
                left.append(LeftOut(str(c.get("name")), problem.kind, problem.reason))
                continue
            c = dict(c, image=_relative(str(image), folder))
        kept.append(c)
    if kept and survey_dict.get("placements"):
        bad = grid_problems(dict(survey_dict, cameras=kept))
        left += bad
        kept = [c for c in kept if c.get("name") not in {x.name for x in bad}]
    if not kept:
        why = "; ".join(f"{x.name}: {x.reason}" for x in left) or "the survey lists no camera"
        raise InputError(f"no photo can be calibrated: {why}")
    write_json(out_path, dict(survey_dict, cameras=kept))
    # read back from the bytes written, as the file in its final folder (its photo paths' base) reads
    return parse_survey(read_json(out_path), path=str(folder / out_path.name)), tuple(left)


def grid_problems(survey_dict: dict) -> list[LeftOut]:
    """The photo entries whose grid does not lie on the dotted tiles of their step (kind "grid"): a dot on
    no tile, on a blank tile, or off the tile's dots (core.calib.observations). Problems of the
    placements themselves (overlapping tiles, a measured tile far from its dots) stay an InputError:
    they concern every photo.

    Raises:
        InputError: the survey is invalid, or its placements are.
    """
    from ..io.survey import parse_survey
    from .observations import build_observations

    survey = parse_survey(survey_dict, check_files=False, require_photos=False)
    out = []
    for c in survey.photos:
        if c.grid is None or c.step is None:
            continue
        try:
            build_observations([c], survey.placements, survey.target, require_points=False)
        except InputError as exc:
            if not (exc.field or "").startswith("cameras["):
                raise
            msg = str(exc)
            prefix = f"field '{exc.field}': "
            msg = msg[msg.index(prefix) + len(prefix) :] if prefix in msg else msg
            out.append(LeftOut(c.name, "grid", msg))
    return out


def _relative(path: str, folder: Path) -> str:
    try:
        return Path(os.path.relpath(path, folder)).as_posix()
    except ValueError:  # another drive (Windows)
        return path


def photo_digest(path: str) -> str:
    """A digest of a photo file's bytes (a re-shot photo has another one)."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def centre_std_mm(entry: dict) -> float | None:
    """The std of a result camera's centre in mm: the length of its x, y, z std (``std.position_m``), the
    measure Predict Accuracy gives too (so predicted and calibrated values compare); None when unknown."""
    std = (entry.get("std") or {}).get("position_m")
    if not std or any(v is None for v in std):
        return None
    return float(np.linalg.norm(np.asarray(std, dtype=float))) * 1000.0


#: Photo file name endings Assign Photos takes (compared case-insensitively).
PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


@dataclass(frozen=True)
class PhotoMatch:
    """Photo files matched to photo entry names by their stem (see :func:`match_photos`)."""

    matched: dict  # entry name -> file name
    ambiguous: dict  # entry name -> [file names] (several files fit: none chosen)
    unmatched: tuple  # entry names no file fits
    unused: tuple  # photo files no entry took


def match_photos(names: Iterable[str], file_names: Iterable[str]) -> PhotoMatch:
    """Match photo entry names to photo files whose name without its ending is the entry's name.

    Only files ending in :data:`PHOTO_SUFFIXES` (any case) count. The exact stem wins; otherwise
    the stem compared case-insensitively. Where several files fit one name (``cam07.png`` and
    ``cam07.JPG``), none is chosen and the name is reported as ambiguous.
    """
    photos = sorted(f for f in file_names if os.path.splitext(f)[1].lower() in PHOTO_SUFFIXES)
    exact: dict[str, list[str]] = {}
    folded: dict[str, list[str]] = {}
    for f in photos:
        stem = os.path.splitext(f)[0]
        exact.setdefault(stem, []).append(f)
        folded.setdefault(stem.casefold(), []).append(f)
    matched, ambiguous, unmatched = {}, {}, []
    for n in names:
        fits = exact.get(n) or folded.get(n.casefold()) or []
        if len(fits) == 1:
            matched[n] = fits[0]
        elif fits:
            ambiguous[n] = list(fits)
        else:
            unmatched.append(n)
    used = set(matched.values()) | {f for fs in ambiguous.values() for f in fs}
    return PhotoMatch(matched, ambiguous, tuple(unmatched), tuple(f for f in photos if f not in used))


@dataclass(frozen=True)
class PhotoGrid:
    """What the grid finder found in one photo entry's photo (:func:`find_photo_grids`).

    Attributes:
        name: the photo entry's name (survey ``cameras[i].name``).
        found: True when the grid was found (a dot or two may be missing, as calibrate accepts them:
            NaN rows in points_px, named in message).
        message: "found 4x5 (light dots)", "not found: <the finder's reason>", or why the photo could not be
            searched (missing, unreadable, another size than the camera's).
        n_candidates: dot-like regions the finder considered (0 when it did not run).
        points_px: (rows*cols, 2) the dots found in the survey grid's order (None: not found).
        preview: the numbered-dots picture written (None: the finder did not run).
        grid_json: the ``domino-grid/1`` file written, as ``find-grid --json`` writes it (None: not run).
    """

    name: str
    found: bool
    message: str
    n_candidates: int = 0
    points_px: np.ndarray | None = None
    preview: Path | None = None
    grid_json: Path | None = None


#: The fields of a survey photo entry the grid finder reads (the rest, e.g. step or pose, does not matter to it).
_FINDER_FIELDS = ("name", "image", "image_size_px", "grid", "dot_polarity")


def preview_stem(name: str) -> str:
    """A photo entry's name as a file name (``cam03.s05`` stays; a path separator or odd character: ``_``)."""
    return re.sub(r"[^\w.-]", "_", name).strip(".") or "photo"


def find_photo_grids(
    survey_dict: dict, out_dir: PathLike, *, max_missing: int = 2, progress: ProgressFn | None = None
) -> tuple[PhotoGrid, ...]:
    """Find the grid in every photo entry's photo as ``calibrate`` does on the survey, and write what was found.

    The finder runs exactly as core.pipeline runs it on that survey (the entry's rows and columns, its dot
    polarity or the target's, the target's tile and dot sizes, the photo checked against ``image_size_px``).
    For each entry it writes ``<entry>.png`` (the numbered dots over the photo) and ``<entry>.json``
    (``domino-grid/1``, as ``find-grid --json``) into ``out_dir``, atomically. One photo's problem never
    loses the others: it is that photo's ``message``.

    Args:
        survey_dict: a ``domino-survey/1`` dict: ``target`` and ``cameras`` with absolute ``image`` paths
            (entries without an image are skipped).
        out_dir: the folder for the previews (created).
        max_missing: a grid lacking up to this many dots is found (``PipelineOptions.max_missing``, as
            ``calibrate --max-missing``; the panel's Missing Dots).
        progress: optional ``progress(done, total, message)``, once per photo.

    Returns:
        One :class:`PhotoGrid` per entry with an image, in the survey's order.

    Raises:
        OutputError: a preview cannot be written (names the file).
    """
    from ..detect.detection import doubtful_sentence
    from ..detect.grid_preview import draw_detection
    from ..io.images import load_image, write_png
    from ..io.outputs import write_error
    from ..pipeline import PipelineOptions, _points_for

    out_dir = Path(out_dir)
    cams = [c for c in survey_dict.get("cameras") or [] if c.get("image")]
    out = []
    for i, c in enumerate(cams):
        name = str(c.get("name"))
        if progress is not None:
            progress(i, len(cams), f"finding the grid in the photo of {name}")
        one = {"format": SURVEY_FORMAT, "cameras": [{k: c[k] for k in _FINDER_FIELDS if k in c}]}
        if survey_dict.get("target") is not None:
            one["target"] = survey_dict["target"]
        try:
            survey = parse_survey(one, path=None, check_files=False)
            photo = survey.photos[0]
            points, det, _ = _points_for(photo, PipelineOptions(max_missing=max_missing), survey)
        except DominoError as exc:
            out.append(PhotoGrid(name, False, str(exc)))
            continue
        stem = preview_stem(name)
        preview, grid_json = out_dir / f"{stem}.png", out_dir / f"{stem}.json"
        try:
            write_png(preview, draw_detection(load_image(photo.image_path), det))  # type: ignore[arg-type]  # _points_for read it
            write_json(grid_json, det.to_dict(image=photo.image_path))
        except OSError as exc:
            raise write_error(exc, preview) from None
        message = (
            f"found {det.rows}x{det.cols} ({det.diagnostics.polarity} dots)"
            if det.found
            else f"not found: {det.reason}"
        )
        if det.found and det.diagnostics.missing_note:
            message += f"; {det.diagnostics.missing_note}"  # solved from the others, as calibrate does
        if det.found and det.doubtful.any():
            message += f"; {doubtful_sentence(det)}"
        out.append(
            PhotoGrid(name, bool(det.found), message, int(det.diagnostics.n_candidates), points, preview, grid_json)
        )
    if progress is not None:
        progress(len(cams), len(cams), "grids searched")
    return tuple(out)
