"""Top view of a Torcs-v0 episode, drawn without TORCS's graphics.

The track comes from the segment table the bridge robot writes (``track_dump``, read by
:mod:`mixgail.envs.torcs.geometry`), turned into a :class:`mixgail.envs.track.Track` once; the
car from the pose the robot reports every step (``info["x"], info["y"], info["yaw"]``, TORCS's
global frame, metres and radians). The picture is the shared renderer's
(:func:`mixgail.envs.render.render_top_view`): the whole circuit, the car in red, its trail.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mixgail.envs.track import Track, build_track

__all__ = ["TorcsTopView", "track_from_dump"]

_SPACING = 2.0
"""Centre-line sample spacing of the drawn track, m."""


def track_from_dump(path: str | Path, name: str) -> Track:
    """The main track of a robot's segment dump as a drawable :class:`Track`."""
    from mixgail.envs.torcs.geometry import load_track_dump

    centre, width = load_track_dump(path).centre_samples(_SPACING)
    # TORCS's hairpins may be tighter than the simulated tracks allow; drawing needs no limit.
    return build_track(name, centre, 0.5 * width, closed=True, ds=_SPACING, panel_length=10.0, scale="racing",
                       max_curvature_width=10.0)


class TorcsTopView:
    """Frames of one env's episodes: ``reset(info)``, ``step(info)``, ``frame()``.

    Args:
        dump: the robot's segment table (written when TORCS starts a race).
        name: the track's name.
        size: (H, W) of a frame in pixels.
    """

    def __init__(self, dump: str | Path, name: str, size: tuple[int, int] = (480, 480)) -> None:
        self.dump = Path(dump)
        self.name = name
        self.size = size
        self._track: Track | None = None
        self._trail: list[tuple[float, float]] = []
        self._pose = np.zeros(3)

    def reset(self, info: dict[str, Any]) -> None:
        self._trail = []
        self.step(info)

    def step(self, info: dict[str, Any]) -> None:
        self._pose = np.array([info["x"], info["y"], info["yaw"]], dtype=np.float64)
        self._trail.append((float(info["x"]), float(info["y"])))

    @property
    def ready(self) -> bool:
        """Whether a pose has been reported (a reset happened)."""
        return bool(self._trail)

    @property
    def track(self) -> Track:
        if self._track is None:
            self._track = track_from_dump(self.dump, self.name)
        return self._track

    def frame(self) -> np.ndarray:
        """(H, W, 3) uint8: the circuit, the car at its last reported pose, its trail."""
        from mixgail.envs.render import render_top_view

        return render_top_view(self.track, self._pose[None], size=self.size,
                               trail=np.asarray(self._trail) if len(self._trail) > 1 else None)
