"""A pinhole camera in the world frame (metres, z up): its matrices and its rays.

The matrices are pyrr's, row-major numpy arrays for row vectors (``p @ view``);
uploaded to GL unchanged (``uniform.write(m.astype("f4").tobytes())``) GL reads
them column-major, i.e. as the transposes its column vectors need, so shaders
write ``u_projection * u_view * vec4(p, 1)``.  :meth:`Camera.ray` casts the same
rays in numpy (image row 0 at the top of the picture), for tests and for
anything that needs to know what a pixel sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pyrr import matrix44

from caustics.core.errors import CausticsError

WORLD_UP = (0.0, 0.0, 1.0)
NORTH = (0.0, 1.0, 0.0)   # the picture's up when looking straight down
MAX_FOV = 170.0           # degrees: wider than this is no longer a pinhole picture
MIN_FOV = 0.1             # degrees: a 300 mm lens sees 4; narrower shows no pool
# m: the GL path draws in float32, which keeps centimetres only within about 100 km
# of the origin; no scene caustics draws is seen from farther.
MAX_COORDINATE = 1e5


@dataclass(frozen=True)
class Camera:
    """``eye`` and ``target`` in metres (world frame), ``fov_deg`` the vertical field
    of view in degrees.  The picture keeps world z up (north up when looking down)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float

    def __post_init__(self) -> None:
        values = (*self.eye, *self.target, self.fov_deg)
        if len(self.eye) != 3 or len(self.target) != 3 \
                or not all(math.isfinite(v) for v in values):
            raise CausticsError(f"camera eye {self.eye}, target {self.target}, fov "
                                f"{self.fov_deg} must be finite 3-vectors (m) and degrees")
        if max(abs(v) for v in (*self.eye, *self.target)) > MAX_COORDINATE:
            raise CausticsError(f"camera eye {self.eye} or target {self.target} lies more than "
                                f"{MAX_COORDINATE:g} m from the origin, where float32 no longer "
                                "keeps centimetres: put the camera near the scene")
        if not MIN_FOV <= self.fov_deg <= MAX_FOV:
            raise CausticsError(f"camera field of view {self.fov_deg:g} deg is out of range: "
                                f"use {MIN_FOV:g} to {MAX_FOV:g} degrees")
        if np.linalg.norm(np.subtract(self.target, self.eye)) < 1e-6:
            raise CausticsError(f"camera target {self.target} is the eye: look at a point "
                                "away from the eye")

    def up(self) -> tuple[float, float, float]:
        """The world direction that is up in the picture's plane: z, or north when the
        camera looks (almost) straight up or down."""
        forward = np.subtract(self.target, self.eye)
        vertical = abs(forward[2]) / np.linalg.norm(forward)
        return NORTH if vertical > 1.0 - 1e-9 else WORLD_UP

    def view(self) -> np.ndarray:
        """4x4 float32 world -> camera matrix (camera looks down its -z)."""
        return matrix44.create_look_at(np.array(self.eye, float), np.array(self.target, float),
                                       np.array(self.up(), float), dtype=np.float32)

    def projection(self, aspect: float, near: float, far: float) -> np.ndarray:
        """4x4 float32 perspective projection; ``aspect`` = width / height, ``near`` and
        ``far`` clip distances (m)."""
        return matrix44.create_perspective_projection(self.fov_deg, aspect, near, far,
                                                      dtype=np.float32)

    def ray(self, x: np.ndarray, y: np.ndarray, width: int, height: int
            ) -> tuple[np.ndarray, np.ndarray]:
        """World origin (3,) and unit directions (..., 3) of the rays through the centres
        of pixels (``x``, ``y``) of a ``width`` x ``height`` picture, row 0 at its top."""
        half = math.tan(math.radians(self.fov_deg) / 2.0)
        sx = (2.0 * (np.asarray(x, float) + 0.5) / width - 1.0) * half * width / height
        sy = (1.0 - 2.0 * (np.asarray(y, float) + 0.5) / height) * half
        local = np.stack([sx, sy, -np.ones_like(sx)], axis=-1)
        # The view matrix's rotation block has the camera's axes as its columns.
        basis = self.view().astype(np.float64)[:3, :3]
        d = local @ basis.T
        return np.array(self.eye, float), d / np.linalg.norm(d, axis=-1, keepdims=True)


def _vector(text: str, name: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CausticsError(f"camera {name} {text!r} is not three finite numbers: write "
                            "x,y,z in metres, e.g. 4,-3,2.5")
    return values  # type: ignore[return-value]


def parse_camera(eye: str, target: str, fov: str) -> Camera:
    """A Camera from "x,y,z" "x,y,z" (m) and "degrees"; CausticsError on bad input."""
    try:
        fov_deg = float(fov)
    except ValueError:
        fov_deg = math.nan
    if not math.isfinite(fov_deg):
        raise CausticsError(f"camera field of view {fov!r} is not a finite number: give "
                            "the vertical field of view in degrees, e.g. 45")
    return Camera(_vector(eye, "eye"), _vector(target, "target"), fov_deg)
