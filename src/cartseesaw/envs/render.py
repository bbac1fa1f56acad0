"""Drawing the rig to scale for ``render_mode="rgb_array"`` and ``"human"`` (matplotlib Agg).

The beam spans the stroke ±``half_stroke`` plus the end stops, tilted by θ about the pivot; the
cart sits at r along it. Lengths are metres on equal axes, so what is drawn is the rig's geometry;
the cart's and the pivot's sizes, which the model does not need, are drawn at a fixed
:data:`CART_LENGTH`.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import numpy as np

from ..errors import ParameterError

WIDTH = 480
HEIGHT = 240
"""Image size [pixels]."""
CART_LENGTH = 0.04
"""Drawn cart length [m] (the model treats the cart as a point mass)."""
BEAM_MARGIN = 0.02
"""Beam drawn beyond each end stop [m]."""


def has_display() -> bool:
    """Whether a window can open: a DISPLAY or WAYLAND_DISPLAY on Linux; always elsewhere."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def render_modes() -> list[str]:
    """The render modes this machine can give: ``human`` only where a display exists.

    Gymnasium's ``check_env`` opens every mode an env declares, so a headless machine declares
    only ``rgb_array``.
    """
    return ["human", "rgb_array"] if has_display() else ["rgb_array"]


def check_render_mode(mode: str | None, modes: list[str]) -> None:
    """Refuse an unknown render mode, and ``human`` without a display, in one line."""
    if mode == "human" and not has_display():
        raise ParameterError(
            "render_mode: got 'human', but no display is available (DISPLAY is not set); "
            "use render_mode='rgb_array'"
        )
    if mode is not None and mode not in modes:
        raise ParameterError(f"render_mode: got {mode!r}, expected one of {modes} or None")


class RigDrawing:
    """A reusable figure that draws one rig state per call (Agg canvas, no pyplot)."""

    def __init__(self, half_stroke: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 80
        self.fig = Figure(figsize=(WIDTH / dpi, HEIGHT / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        span = half_stroke + BEAM_MARGIN
        ax.set_xlim(-1.15 * span, 1.15 * span)
        ax.set_ylim(-0.5 * span, 0.5 * span)
        ax.set_aspect("equal")
        ax.axis("off")
        self.half_stroke = half_stroke
        self.span = span
        (self.beam,) = ax.plot([], [], color="0.25", lw=4, solid_capstyle="butt")
        (self.stops,) = ax.plot([], [], "s", color="0.1", ms=6)
        (self.cart,) = ax.plot([], [], color="tab:blue", lw=10, solid_capstyle="butt")
        (self.target,) = ax.plot([], [], "v", color="tab:red", ms=8)
        ax.plot([0.0], [-0.012], "^", color="0.4", ms=14)
        self.label = ax.text(-1.1 * span, 0.42 * span, "", fontsize=9, va="top")
        self._human: Any = None

    def draw(self, x: np.ndarray, r_star: float, t: float) -> np.ndarray:
        """The image (HEIGHT, WIDTH, 3) uint8 of state ``x`` with the set point ``r_star`` [m]."""
        r, theta = float(x[0]), float(x[2])
        c, s = math.cos(theta), math.sin(theta)
        h, span = self.half_stroke, self.span
        self.beam.set_data([-span * c, span * c], [-span * s, span * s])
        self.stops.set_data([-h * c, h * c], [-h * s, h * s])
        a, b = r - 0.5 * CART_LENGTH, r + 0.5 * CART_LENGTH
        lift = 0.008
        self.cart.set_data(
            [a * c - lift * s, b * c - lift * s], [a * s + lift * c, b * s + lift * c]
        )
        self.target.set_data([r_star * c - 0.03 * s], [r_star * s + 0.03 * c])
        self.label.set_text(
            f"t = {t:5.2f} s   r = {1e3 * r:6.1f} mm   θ = {math.degrees(theta):5.2f}°"
        )
        self.canvas.draw()
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[:, :, :3])

    def show(self, image: np.ndarray, fps: float) -> None:
        """Show ``image`` in a window (``human`` mode), paced at ``fps``."""
        import matplotlib.pyplot as plt

        if self._human is None:
            plt.ion()
            fig, ax = plt.subplots(figsize=(WIDTH / 80, HEIGHT / 80), dpi=80)
            ax.axis("off")
            self._human = (fig, ax.imshow(image))
        fig, im = self._human
        im.set_data(image)
        fig.canvas.draw_idle()
        plt.pause(1.0 / fps)

    def close(self) -> None:
        """Close the window, if one was opened."""
        if self._human is not None:
            import matplotlib.pyplot as plt

            plt.close(self._human[0])
            self._human = None
