"""``rgb_array`` rendering of one rovtune episode with matplotlib's Agg canvas.

A frame follows the vehicle: the main view is a square window of ``2 radius`` metres centred on
it, so that errors of a metre are visible, with the path, the trajectory flown so far and the
vehicle as a triangle pointing along its heading. An inset shows the whole path with the
trajectory and the window. A text box gives the time, the cross-track error and the gains in
use; an arrow in the corner shows the ocean current (direction and speed). Axes are in the NED
horizontal plane drawn as charts are (east to the right, north up), in metres.

``view="whole"`` draws the whole path in the main view instead (no inset).

No pyplot, no global figure state and no GUI backend: every renderer owns its own
:class:`matplotlib.figure.Figure` on a :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`,
so rendering works headless and in threads. matplotlib is imported only when a renderer is
created. :mod:`rovtune.animate` draws its animations with the same renderer.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

#: Default frame size in pixels (width, height).
DEFAULT_SIZE = (480, 480)
#: Default half-width (m) of the window that follows the vehicle.
DEFAULT_RADIUS = 15.0
#: Views a renderer draws.
VIEWS = ("follow", "whole")


class TrajectoryRecorder:
    """Poses of one episode, one entry per decision step, with what the frames show beside the
    pose: time (s), cross-track error (m), gains in use and current velocity (north, east; m/s).

    Kept by the environments only when ``render_mode == "rgb_array"``. The extra entries are
    optional (``None`` when not recorded).
    """

    def __init__(self) -> None:
        self.x: list[float] = []
        self.y: list[float] = []
        self.psi: list[float] = []
        self.t: list[float | None] = []
        self.l_n: list[float | None] = []
        self.gains: list[np.ndarray | None] = []
        self.current: list[tuple[float, float] | None] = []

    def __len__(self) -> int:
        return len(self.x)

    def clear(self) -> None:
        """Forget the trajectory (a new episode starts)."""
        for entries in (self.x, self.y, self.psi, self.t, self.l_n, self.gains, self.current):
            entries.clear()

    def append(
        self,
        x: float,
        y: float,
        psi: float,
        *,
        t: float | None = None,
        l_n: float | None = None,
        gains: Sequence[float] | None = None,
        current: tuple[float, float] | None = None,
    ) -> None:
        """Add the pose (and what else is known) at the current decision step."""
        self.x.append(float(x))
        self.y.append(float(y))
        self.psi.append(float(psi))
        self.t.append(None if t is None else float(t))
        self.l_n.append(None if l_n is None else float(l_n))
        self.gains.append(None if gains is None else np.array(gains, dtype=np.float64))
        self.current.append(None if current is None else (float(current[0]), float(current[1])))

    def append_state(self, state: dict[str, np.ndarray], gains: np.ndarray, env: int = 0) -> None:
        """Add environment ``env``'s pose, time, cross-track error and current from an
        :meth:`rovtune.Engine.state` dict and its gains from :meth:`rovtune.Engine.gains`."""
        st = state
        self.append(st["x"][env], st["y"][env], st["psi"][env], t=st["time"][env], l_n=st["l_n"][env],
                    gains=gains[env], current=(st["current_x"][env], st["current_y"][env]))


def gains_text(gains: Sequence[float] | None) -> str:
    """The gains in use as three short lines (angles in degrees), in :data:`rovtune.GAIN_NAMES`
    order; empty when unknown."""
    if gains is None:
        return ""
    g = [float(v) for v in gains]
    if len(g) < 9:
        return ""
    return (f"K {g[0]:.2f}  \u03bb {g[1]:.2f}  Ge {math.degrees(g[2]):.1f}\u00b0  Gu {g[3]:.3f}\n"
            f"Kp {g[4]:.2f}  KI {g[5]:.2f}  KD {g[6]:.2f}\n"
            f"k_N {g[7]:.3f} 1/m  \u03c8_l {math.degrees(g[8]):.1f}\u00b0")


class TrajectoryRenderer:
    """Draws path, trajectory, vehicle, gains and current into an ``(height, width, 3)``
    ``uint8`` array (:meth:`render`), or into its figure for an animation (:meth:`draw`)."""

    def __init__(
        self,
        width: int = DEFAULT_SIZE[0],
        height: int = DEFAULT_SIZE[1],
        *,
        view: str = "follow",
        radius: float = DEFAULT_RADIUS,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if view not in VIEWS:
            raise ValueError(f"view: expected one of {list(VIEWS)}, got {view!r}")
        if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius: expected a positive number of metres, got {radius!r}")
        dpi = 80
        self.width, self.height = int(width), int(height)
        self.view, self.radius = view, float(radius)
        self.figure = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        self._canvas = FigureCanvasAgg(self.figure)
        self._axes = self.figure.add_subplot(1, 1, 1)
        # a fixed layout (room for the labels): tight_layout per frame was half the drawing time
        self.figure.subplots_adjust(left=0.15, right=0.97, bottom=0.11, top=0.93)

    def render(self, path_xy: np.ndarray, trajectory: TrajectoryRecorder, title: str = "") -> np.ndarray:
        """One frame of the trajectory's last pose. ``path_xy`` has shape ``(n, 2)`` with columns
        NED ``x`` (north), ``y`` (east), in metres."""
        self.draw(path_xy, trajectory, title)
        self._canvas.draw()
        frame = np.asarray(self._canvas.buffer_rgba())[..., :3]
        return np.array(frame, dtype=np.uint8, copy=True)

    def draw(
        self,
        path_xy: np.ndarray,
        trajectory: TrajectoryRecorder,
        title: str = "",
        upto: int | None = None,
    ) -> None:
        """Draw the frame of pose ``upto`` (default: the last) into the figure, without
        rasterising it (:meth:`render` does, an animation writer too)."""
        from matplotlib.patches import Polygon, Rectangle

        ax = self._axes
        ax.clear()
        path_xy = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        n = len(trajectory) if upto is None else min(int(upto) + 1, len(trajectory))
        xs, ys = np.asarray(trajectory.x[:n]), np.asarray(trajectory.y[:n])
        if path_xy.size:
            ax.plot(path_xy[:, 1], path_xy[:, 0], "--", color="0.45", lw=1.2, label="path")
        if n:
            ax.plot(ys, xs, "-", color="tab:blue", lw=1.6, label="trajectory")
            x, y, psi = xs[-1], ys[-1], trajectory.psi[n - 1]
            if self.view == "follow":
                half = self.radius
            else:
                points = np.concatenate([path_xy, np.stack([xs, ys], axis=1)]) if path_xy.size else (
                    np.stack([xs, ys], axis=1))
                half = 0.5 * float(np.ptp(points, axis=0).max()) if len(points) > 1 else 10.0
            length = max(0.08 * half, 0.5)
            # heading psi from north, clockwise: in (east, north) axes the nose points (sin, cos)
            nose = (y + length * np.sin(psi), x + length * np.cos(psi))
            left = (y + 0.4 * length * np.sin(psi - 2.5), x + 0.4 * length * np.cos(psi - 2.5))
            right = (y + 0.4 * length * np.sin(psi + 2.5), x + 0.4 * length * np.cos(psi + 2.5))
            ax.add_patch(Polygon([nose, left, right], closed=True, color="tab:red", zorder=3))
            if self.view == "follow":
                ax.set_xlim(y - half, y + half)
                ax.set_ylim(x - half, x + half)
                ax.set_aspect("equal", adjustable="box")
            else:
                ax.set_aspect("equal", adjustable="datalim")
            self._draw_text(ax, trajectory, n - 1)
            self._draw_current(ax, trajectory.current[n - 1])
        else:
            ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        if title:
            ax.set_title(title, fontsize=9)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(loc="upper right", fontsize=7)
        if self.view == "follow":
            inset = ax.inset_axes([0.70, 0.02, 0.28, 0.28])  # a child of ax: clear() removed the last
            if path_xy.size:
                inset.plot(path_xy[:, 1], path_xy[:, 0], "--", color="0.45", lw=0.8)
            if n:
                inset.plot(ys, xs, "-", color="tab:blue", lw=0.8)
                inset.plot([ys[-1]], [xs[-1]], "o", color="tab:red", ms=3)
                inset.add_patch(Rectangle((ys[-1] - self.radius, xs[-1] - self.radius), 2 * self.radius,
                                          2 * self.radius, fill=False, lw=0.6, color="tab:red"))
            inset.set_aspect("equal", adjustable="datalim")
            inset.tick_params(labelsize=5, length=2, pad=1)
            inset.set_xlabel("east (m)", fontsize=5, labelpad=0)
            inset.set_ylabel("north (m)", fontsize=5, labelpad=0)
            inset.set_facecolor((1, 1, 1, 0.85))

    @staticmethod
    def _draw_text(ax: Any, trajectory: TrajectoryRecorder, i: int) -> None:
        lines = []
        t, l_n = trajectory.t[i], trajectory.l_n[i]
        if t is not None:
            lines.append(f"t {t:.1f} s" + ("" if l_n is None else f"   l_n {l_n:+.2f} m"))
        text = gains_text(trajectory.gains[i])
        if text:
            lines.append(text)
        if lines:
            ax.text(0.02, 0.98, "\n".join(lines), transform=ax.transAxes, va="top", ha="left", fontsize=7,
                    family="monospace", bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.85},
                    zorder=5)

    @staticmethod
    def _draw_current(ax: Any, current: tuple[float, float] | None) -> None:
        if current is None:
            return
        north, east = current
        speed = math.hypot(north, east)
        base = (0.2, 0.24)  # axes fraction, lower left: the arrow (at most 0.18 long) stays inside
        label = f"current {speed:.2f} m/s" if speed >= 1e-3 else "no current"
        ax.text(0.02, 0.02, label, transform=ax.transAxes, ha="left", va="bottom", fontsize=7,
                color="tab:green", zorder=5)
        if speed < 1e-3:
            return
        length = 0.04 + 0.14 * min(speed / 0.5, 1.0)  # axes fraction; 0.5 m/s and more: full length
        tip = (base[0] + length * east / speed, base[1] + length * north / speed)
        ax.annotate("", xy=tip, xytext=base, xycoords="axes fraction", textcoords="axes fraction",
                    arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 1.8}, zorder=5)

    def close(self) -> None:
        """Release the figure."""
        self.figure.clear()

    def __getstate__(self) -> dict[str, Any]:  # figures are rebuilt, not pickled
        return {"width": self.width, "height": self.height, "view": self.view, "radius": self.radius}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["width"], state["height"], view=state.get("view", "follow"),  # type: ignore[misc]
                      radius=state.get("radius", DEFAULT_RADIUS))
