"""The CMU VASC "house" motion sequence as a point-view matrix (tracks by Rahul Raguram):
101 frames x 215 points, every point seen in every frame, under
`<root>/cmu-house/PointViewMatrix.txt` (a 2M x N measurement matrix, datasets.matrix).

No cameras, no truth, no intrinsics: scored by `fit_px`. The images are not in the data:
`image_size` (px) is assumed from the coordinates' range and the principal point put at
its centre; `f` (px) is an assumed focal length for the methods that need K (null: they
skip).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from bench.types import InputError, Sequence
from datasets.matrix import load_measurement_matrix
from datasets.pba import image_camera
from datasets.recorded import Recorded, image_size


@dataclass
class CmuHouse(Recorded):
    """CMU house: 101 frames x 215 complete tracks; `image_size` [width, height] px gives the
    principal point (its centre), `f` an assumed focal length (null: no K)."""

    label: ClassVar[str] = "cmu_house"
    folder: str = "cmu-house"
    file: str = "PointViewMatrix.txt"
    image_size: Any = (512, 480)
    f: Any = None

    def load(self, path: Path) -> Sequence:
        size = image_size("cmu_house", self.image_size)
        K, principal_point = image_camera("cmu_house", size, self.f)
        tracks = load_measurement_matrix(path / self.file, float("nan"))  # no missing marker
        try:
            return Sequence("cmu_house", tracks, K, principal_point, meta={"source": path.name},
                            image_size=size)
        except InputError as exc:
            raise InputError(f"{path / self.file}: {exc}") from None
