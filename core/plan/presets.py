"""Camera presets (sensor, lens, resolution) for planned cameras."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CameraPreset:
    """A camera body + lens: image size (px), effective pixel size (mm), focal length (mm)."""

    id: str
    label: str
    image_size_wh: tuple[int, int]
    pixel_size_mm: tuple[float, float]
    focal_length_mm: float


PRESETS = (
    CameraPreset("paper_6mm", "640x480, 6 mm (Olsen & Hoover)", (640, 480), (0.0074, 0.0074), 6.0),
    CameraPreset("paper_3_5mm", "640x480, 3.5 mm wide (Olsen & Hoover)", (640, 480), (0.0074, 0.0074), 3.5),
    CameraPreset("hd_1080p", '1920x1080, 1/2.8" sensor, 4 mm', (1920, 1080), (0.0029, 0.0029), 4.0),
    CameraPreset("uhd_4k", '3840x2160, 1/1.8" sensor, 6 mm', (3840, 2160), (0.0020, 0.0020), 6.0),
)


def preset(preset_id: str) -> CameraPreset:
    """The preset with ``preset_id`` (ValueError naming the valid ids otherwise)."""
    for p in PRESETS:
        if p.id == preset_id:
            return p
    raise ValueError(f"unknown camera preset {preset_id!r}; use one of {', '.join(p.id for p in PRESETS)}")
