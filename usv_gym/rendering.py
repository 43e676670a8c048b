"""Rendering of the vessel, its track and the reference (matplotlib, imported only when rendering)."""

from __future__ import annotations

import math

import numpy as np

from .paths import reference_batch


class Renderer:
    """Draws one frame per call: the whole reference path, the track so far, the vessel and its target."""

    def __init__(self, env, human: bool = False, size: tuple[int, int] = (480, 480)):
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self.env = env
        self.human = human
        self.plt = plt
        dpi = 96
        self.fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        if not human:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.1, 0.08, 0.86, 0.86))
        sim = env.sim
        ts = np.linspace(0.0, sim.n_steps * sim.dt, 600)
        self.path_xy = reference_batch(sim.pp[0], ts)[:, :2]
        if human:
            plt.ion()
            self.fig.show()

    def draw(self, track):
        env, ax = self.env, self.ax
        sim = env.sim
        ax.clear()
        tr = np.asarray(track)
        # Earth frame: x north-up drawn as the horizontal axis, y to the right as vertical (x→y = +ψ).
        ax.plot(self.path_xy[:, 0], self.path_xy[:, 1], color="0.6", lw=1.0, ls="--", label="reference")
        ax.plot(tr[:, 0], tr[:, 1], color="tab:blue", lw=1.5, label="track")
        x, y, psi = sim.state[0, :3]
        ref = sim.ref[0]
        ax.plot(ref[0], ref[1], "o", color="tab:red", ms=5, label="target")
        span = max(np.ptp(np.r_[self.path_xy[:, 0], tr[:, 0]]), np.ptp(np.r_[self.path_xy[:, 1], tr[:, 1]]), 1e-6)
        L = max(env.vessel.length, span / 25.0)  # draw the hull large enough to see
        B = L * env.vessel.beam / env.vessel.length
        hull = np.array([[0.5, 0.0], [0.25, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.25, -0.5]]) * [L, B]
        c, s = math.cos(psi), math.sin(psi)
        pts = hull @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.fill(pts[:, 0], pts[:, 1], color="tab:orange", zorder=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{env.scenario.name}  t = {env.t:6.1f} s  e = {sim.epos[0]:.2f} m", fontsize=9)
        ax.legend(loc="upper left", fontsize=7)
        self.fig.canvas.draw()
        if self.human:
            self.plt.pause(0.001)
            return None
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[:, :, :3])

    def close(self):
        self.plt.close(self.fig)
