"""``rgb_array`` rendering of one rovtune environment with matplotlib's Agg canvas.

A frame shows the path of the current episode (from :meth:`rovtune.Engine.path_points`), the
trajectory flown so far (one point per decision step) and the vehicle as a triangle pointing
along its heading, in the NED horizontal plane drawn the way charts are: east to the right,
north up. No pyplot, no global figure state and no GUI backend: every renderer owns its own
:class:`matplotlib.figure.Figure` on a :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`,
so rendering works headless and in threads. matplotlib is imported only when a renderer is
created.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Default frame size in pixels (width, height).
DEFAULT_SIZE = (480, 480)


class TrajectoryRecorder:
    """Positions and headings of one episode, one entry per decision step.

    Kept by the environments only when ``render_mode == "rgb_array"``.
    """

    def __init__(self) -> None:
        self.x: list[float] = []
        self.y: list[float] = []
        self.psi: list[float] = []

    def clear(self) -> None:
        """Forget the trajectory (a new episode starts)."""
        self.x.clear()
        self.y.clear()
        self.psi.clear()

    def append(self, x: float, y: float, psi: float) -> None:
        """Add the pose at the current decision step."""
        self.x.append(float(x))
        self.y.append(float(y))
        self.psi.append(float(psi))


class TrajectoryRenderer:
    """Draws path, trajectory and vehicle into an ``(height, width, 3)`` ``uint8`` array."""

    def __init__(self, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1]) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 80
        self.width, self.height = int(width), int(height)
        self._figure = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        self._canvas = FigureCanvasAgg(self._figure)
        self._axes = self._figure.add_subplot(1, 1, 1)

    def render(
        self,
        path_xy: np.ndarray,
        trajectory: TrajectoryRecorder,
        title: str = "",
    ) -> np.ndarray:
        """One frame. ``path_xy`` has shape ``(n, 2)`` with columns NED ``x`` (north), ``y`` (east)."""
        from matplotlib.patches import Polygon

        ax = self._axes
        ax.clear()
        path_xy = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        if path_xy.size:
            ax.plot(path_xy[:, 1], path_xy[:, 0], "--", color="0.45", lw=1.2, label="path")
        xs, ys = np.asarray(trajectory.x), np.asarray(trajectory.y)
        if xs.size:
            ax.plot(ys, xs, "-", color="tab:blue", lw=1.6, label="trajectory")
            points = np.concatenate([path_xy, np.stack([xs, ys], axis=1)]) if path_xy.size else (
                np.stack([xs, ys], axis=1)
            )
            span = float(np.ptp(points, axis=0).max()) if len(points) > 1 else 10.0
            length = max(0.04 * span, 1.0)
            x, y, psi = xs[-1], ys[-1], trajectory.psi[-1]
            # heading psi from north, clockwise: in (east, north) axes the nose points (sin, cos)
            nose = (y + length * np.sin(psi), x + length * np.cos(psi))
            left = (y + 0.4 * length * np.sin(psi - 2.5), x + 0.4 * length * np.cos(psi - 2.5))
            right = (y + 0.4 * length * np.sin(psi + 2.5), x + 0.4 * length * np.cos(psi + 2.5))
            ax.add_patch(Polygon([nose, left, right], closed=True, color="tab:red", zorder=3))
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        if title:
            ax.set_title(title, fontsize=9)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(loc="upper right", fontsize=7)
        self._figure.tight_layout()
        self._canvas.draw()
        frame = np.asarray(self._canvas.buffer_rgba())[..., :3]
        return np.array(frame, dtype=np.uint8, copy=True)

    def close(self) -> None:
        """Release the figure."""
        self._figure.clear()

    def __getstate__(self) -> dict[str, Any]:  # figures are rebuilt, not pickled
        return {"width": self.width, "height": self.height}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["width"], state["height"])  # type: ignore[misc]
