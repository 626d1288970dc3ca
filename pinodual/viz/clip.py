"""Animation clips: per node, a position and a quaternion per frame, as float32 arrays.

A clip is sampled at a fixed rate (frames/s) and holds only transforms, no
geometry. :data:`MAX_FRAMES` bounds its length, checked by :func:`frame_count`
before any frame is computed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import VisualizationError

__all__ = ["MAX_FRAMES", "Clip", "frame_count"]

MAX_FRAMES = 100_000
"""Most frames an animation clip may have (about 55 min at 30 frames/s)."""


class Clip:
    """An animation: per node, position and quaternion tracks as float32 arrays.

    meshcat's own clip stores every key as a map; this one hands three.js the
    ``times``/``values`` arrays it builds its tracks from.
    """

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.tracks: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}

    def lower(self) -> list[dict[str, Any]]:
        """The clip as meshcat's ``set_animation`` sends it: one entry per node path."""
        import umsgpack

        def track(name: str, kind: str, values: NDArray[np.float32]) -> dict[str, Any]:
            times = np.arange(values.shape[0], dtype=np.float32)
            return {"name": name, "type": kind,
                    "times": umsgpack.Ext(0x17, times.tobytes()),
                    "values": umsgpack.Ext(0x17, np.ascontiguousarray(values).tobytes())}

        return [{"path": path, "clip": {"fps": self.fps, "name": "default", "tracks": [
                    track(".position", "vector3", p), track(".quaternion", "quaternion", q)]}}
                for path, (p, q) in self.tracks.items()]


def frame_count(t: NDArray[np.float64], fps: float) -> int:
    """Frames of a clip of samples ``t`` [s] at ``fps``, checked against :data:`MAX_FRAMES`."""
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise VisualizationError(f"fps must be between 1 and 240, got {fps!r}")
    if t.ndim != 1 or t.size < 1:
        raise VisualizationError(f"t must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise VisualizationError("t must be finite")
    if not np.all(np.diff(t) > 0):
        raise VisualizationError("t must be strictly increasing")
    duration = float(t[-1] - t[0])
    if not duration * fps + 1 <= MAX_FRAMES:
        raise VisualizationError(
            f"the clip would have {duration * fps + 1:.3g} frames ({duration:.3g} s at "
            f"{fps:g} frames/s); at most {MAX_FRAMES} are allowed")
    return max(2, round(duration * fps) + 1)
