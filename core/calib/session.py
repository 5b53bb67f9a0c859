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
the cameras is core.report.verdict.compare_with_previous).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..io.survey import Survey, parse_survey, read_json, write_json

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
