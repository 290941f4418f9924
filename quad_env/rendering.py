"""Off-screen rendering of one environment: body axes against desired axes, and the payload position."""

from __future__ import annotations

import numpy as np


def render_frame(
    R: np.ndarray, R_d: np.ndarray, payload_centre: np.ndarray, time: float, error: float, size: int = 400
) -> np.ndarray:
    """An RGB image ``(size, size, 3)`` uint8, drawn with matplotlib's Agg backend (no display needed).

    Solid lines: body axes x, y, z (red, green, blue) of ``R``; dashed: the desired axes of ``R_d``; a black dot:
    the payload centre (body frame, m) in the inertial frame; arms of the vehicle in grey.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size / 100, size / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    colours = ("tab:red", "tab:green", "tab:blue")
    for frame, style, lw in ((R, "-", 2.5), (R_d, "--", 1.2)):  # body axes, then the desired ones
        name = "body" if frame is R else "desired"
        for k, axis in enumerate("xyz"):
            ends = np.stack([np.zeros(3), frame[:, k]], axis=1)
            ax.plot(*ends, color=colours[k], lw=lw, ls=style, label=f"{name} {axis}")
    arm = 0.6
    for direction in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
        ends = R @ np.stack([-arm * direction, arm * direction], axis=1)
        ax.plot(*ends, color="grey", lw=4, alpha=0.6)
    p = R @ (np.asarray(payload_centre) * 2.0)  # drawn at twice scale to be visible
    ax.scatter(*p, color="black", s=30, label="payload CoG (x2)")
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(-1, 1)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    ax.set_title(f"t = {time:5.2f} s   e = {error:.2e}", fontsize=9)
    ax.legend(loc="lower left", fontsize=6, ncol=3, frameon=False)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
