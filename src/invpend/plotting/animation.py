"""Animation of a simulated run: the cart on its track, the pendulum, the force.

Frames are drawn one at a time.  MP4 pipes them to ffmpeg, so a long run
never holds its frames in memory; GIF frames go to temporary PNGs and Pillow
assembles them, holding the quantized (64-colour) frames while it writes:
use MP4 for long runs.  GIF delays are whole hundredths of a second, so a
GIF's frame rate is rounded to one that keeps real time (25 fps exactly, 30
becomes 33.3).
Real time by default: ``fps`` frames per second of video, ``speed`` seconds of
simulation per second of video.
"""

from __future__ import annotations

import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrow, Rectangle

from ..errors import InvpendError
from ..sim.trajectory import Trajectory

CART_W, CART_H = 0.16, 0.08  # [m]
#: the cart-pole drawing keeps below this fraction of the axes height; the labels sit above it
LABEL_BAND = 0.84


def ffmpeg_path() -> str | None:
    """An ffmpeg binary: imageio-ffmpeg's own, else one on the PATH."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


class _Scene:
    """The figure and the artists that change from frame to frame."""

    def __init__(self, traj: Trajectory, *, plots: bool, title: str, dpi: int):
        self.traj = traj
        loop = traj.loop
        self.pend_len = 2 * loop.params.l  # drawn as a rod whose centre of mass is at l
        x = traj.column("x")
        if math.isfinite(loop.x_limit):
            half = loop.x_limit + CART_W
        else:
            half = max(0.5, float(np.max(np.abs(x))) + CART_W + 0.1)
        self.fig = Figure(figsize=(10, 4.2) if plots else (6.4, 4.2), dpi=dpi, layout="constrained")
        if plots:
            gs = self.fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
            ax = self.fig.add_subplot(gs[:, 0])
            self.ax_th = self.fig.add_subplot(gs[0, 1])
            self.ax_x = self.fig.add_subplot(gs[1, 1], sharex=self.ax_th)
        else:
            ax = self.fig.add_subplot()
            self.ax_th = self.ax_x = None
        self.ax = ax
        reach = self.pend_len + 0.1
        ax.set_xlim(-half - 0.05, half + 0.05)
        # room above the pendulum's reach for the labels (the top 1 - LABEL_BAND of the axes)
        ax.set_ylim(-reach, reach + 0.05 + (2 * reach + 0.05) * (1 - LABEL_BAND) / LABEL_BAND)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_yticks([])
        ax.axhline(0.0, color="0.4", linewidth=2, zorder=0)
        if math.isfinite(loop.x_limit):
            for s in (-1, 1):  # stopping below the band of the t = and u = labels
                ax.axvline(s * loop.x_limit, ymax=LABEL_BAND, color="tab:red", linewidth=2, linestyle="--")
            ax.text(loop.x_limit, -reach + 0.02, " track end", color="tab:red", fontsize=8, va="bottom")
        self.cart = Rectangle((0, 0), CART_W, CART_H, facecolor="#4a6fa5", edgecolor="k", zorder=3)
        ax.add_patch(self.cart)
        (self.rod,) = ax.plot([], [], "-", color="#b03a2e", linewidth=4, solid_capstyle="round", zorder=4)
        (self.bob,) = ax.plot([], [], "o", color="#b03a2e", markersize=6, zorder=5)
        self.force_arrow = None
        self.dist_arrow = None
        self.time_text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=10, zorder=7)
        self.force_text = ax.text(0.98, 0.97, "", transform=ax.transAxes, va="top", ha="right", fontsize=9, zorder=7)
        # arrows: the controller's force and the disturbance each scaled to their own largest value
        self.u_scale = max(1e-9, float(np.max(np.abs(traj.u)))) / (0.35 * half)  # [N per m of arrow]
        self.d_scale = max(1e-9, float(np.max(np.abs(traj.d)))) / (0.35 * half)
        self.t_prev = -np.inf
        ax.set_title(title or traj.loop.controller.kind)
        if plots:
            t = traj.t
            for a, name, label in ((self.ax_th, "theta", "θ [rad]"), (self.ax_x, "x", "x [m]")):
                a.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1)
                y = traj.column(name)
                pad = 0.05 * (np.ptp(y) or 1.0)
                a.set_ylim(float(np.min(y)) - pad, float(np.max(y)) + pad)
                a.set_ylabel(label)
                a.grid(True)
            self.ax_x.set_xlabel("time [s]")
            (self.line_th,) = self.ax_th.plot([], [], "b-", linewidth=1.5)
            (self.line_x,) = self.ax_x.plot([], [], "g-", linewidth=1.5)
        # lay the figure out once: constrained layout on every frame is most of the drawing time
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.draw(float(traj.t[0]) if traj.t.size else 0.0)
        FigureCanvasAgg(self.fig).draw()
        self.fig.set_layout_engine("none")

    def draw(self, t: float) -> None:
        tr = self.traj
        th = float(np.interp(t, tr.t, tr.z[:, 0]))
        x = float(np.interp(t, tr.t, tr.z[:, 2]))
        i = min(int(np.searchsorted(tr.t, t, side="right")) - 1, len(tr.t) - 1)
        u = float(tr.u[max(i, 0)])
        # the disturbance acting since the previous frame (a 1 ms pulse falls between frames)
        window = (tr.t > self.t_prev) & (tr.t <= t)
        d = float(tr.d[max(i, 0)])
        if np.any(window):
            dw = tr.d[window]
            d = float(dw[np.argmax(np.abs(dw))])
        self.t_prev = t
        self.cart.set_xy((x - CART_W / 2, -CART_H / 2))
        tip = (x + self.pend_len * math.sin(th), self.pend_len * math.cos(th))
        self.rod.set_data([x, tip[0]], [0.0, tip[1]])
        self.bob.set_data([tip[0]], [tip[1]])
        for arrow in (self.force_arrow, self.dist_arrow):
            if arrow is not None:
                arrow.remove()
        self.force_arrow = self._arrow(x, u / self.u_scale, -CART_H / 2 - 0.03, "#1e8449")
        self.dist_arrow = self._arrow(x, d / self.d_scale, CART_H / 2 + 0.03, "#ca6f1e") if abs(d) > 0 else None
        self.time_text.set_text(f"t = {t:6.2f} s")
        self.force_text.set_text(f"u = {u:6.2f} N" + (f"\nd = {d:6.2f} N" if abs(d) > 0 else ""))
        if self.ax_th is not None:
            k = max(i, 0) + 1
            self.line_th.set_data(tr.t[:k], tr.z[:k, 0])
            self.line_x.set_data(tr.t[:k], tr.z[:k, 2])

    def _arrow(self, x: float, length: float, y: float, color: str):
        if abs(length) < 1e-4:
            return None
        start = x - CART_W / 2 if length > 0 else x + CART_W / 2
        arrow = FancyArrow(
            start - length,
            y,
            length,
            0.0,
            width=0.012,
            head_width=0.04,
            head_length=min(0.04, abs(length)),
            length_includes_head=True,
            color=color,
            zorder=6,
        )
        self.ax.add_patch(arrow)
        return arrow


def _progress(total: int, quiet: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="rendering", disable=quiet or not sys.stderr.isatty(), file=sys.stderr)


MAX_FRAMES = 20_000


def gif_delay_ms(fps: float) -> int:
    """GIF stores frame delays in hundredths of a second (and players treat < 20 ms as slow):
    the delay actually written for ``fps``.

    Parameters
    ----------
    fps : float
        Frames per second asked for [Hz].

    Returns
    -------
    int
        The frame delay written [ms], a multiple of 10, at least 20.
    """
    return max(20, 10 * int(round(100.0 / fps)))


def frame_times(traj: Trajectory, fps: float, speed: float) -> np.ndarray:
    """Simulation times of the frames: real time times ``speed``.

    Parameters
    ----------
    traj : invpend.sim.trajectory.Trajectory
        The simulated run.
    fps : float
        Frames per second [Hz].
    speed : float
        Simulated seconds per second of playback.

    Returns
    -------
    ndarray
        The frame times [s], from the first sample to the last.
    """
    if not (fps > 0 and speed > 0):
        raise InvpendError(f"--fps and --speed must be > 0, got {fps!r} and {speed!r}")
    t_end = float(traj.t[-1]) if traj.t.size else 0.0
    if t_end * fps / speed > MAX_FRAMES:
        raise InvpendError(f"that is more than {MAX_FRAMES} frames: lower --fps, raise --speed or shorten --duration")
    return np.arange(0.0, t_end + 1e-12, speed / fps)


def animate(
    traj: Trajectory,
    path: str | Path,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    plots: bool = True,
    title: str = "",
    dpi: int = 80,
    quiet: bool = False,
) -> Path:
    """Write the animation of ``traj`` to ``path`` (.gif or .mp4); returns the path.

    Parameters
    ----------
    traj : invpend.sim.trajectory.Trajectory
        The simulated run.
    path : str or pathlib.Path
        The file; ``.gif`` or ``.mp4`` (needs ffmpeg: extra ``video``).
    fps : float
        Frames per second [Hz].
    speed : float
        Simulated seconds per second of playback.
    plots : bool
        Draw theta, x and u against time beside the cart.
    title : str
        The animation's title.
    dpi : int
        Resolution [1/inch].
    quiet : bool
        No progress bar on stderr.

    Returns
    -------
    pathlib.Path
        The file written (complete, or not at all).
    """
    path = Path(path)
    kind = path.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise InvpendError(f"the animation file must end in .gif or .mp4, got {path.name!r}")
    ffmpeg = None
    if kind == ".mp4":
        ffmpeg = ffmpeg_path()
        if ffmpeg is None:
            raise InvpendError("MP4 needs ffmpeg: pip install imageio-ffmpeg (or install ffmpeg), or write a .gif")
    if kind == ".gif":
        fps = 1000.0 / gif_delay_ms(fps)  # real time with the delay GIF can store
    times = frame_times(traj, fps, speed)
    scene = _Scene(traj, plots=plots, title=title, dpi=dpi)
    bar = _progress(len(times), quiet)
    try:
        if kind == ".mp4":
            _write_mp4(scene, times, path, fps, ffmpeg, bar)
        else:
            _write_gif(scene, times, path, fps, bar)
    finally:
        bar.close()
    return path


def _write_mp4(scene: _Scene, times, path: Path, fps: float, ffmpeg: str, bar) -> None:
    import logging
    import subprocess

    import matplotlib
    from matplotlib.animation import FFMpegWriter

    matplotlib.rcParams["animation.ffmpeg_path"] = ffmpeg
    writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    log = logging.getLogger("matplotlib.animation")
    level = log.level
    log.setLevel(logging.ERROR)  # matplotlib logs ffmpeg's own output as a warning when ffmpeg stops
    try:
        with writer.saving(scene.fig, str(path), dpi=scene.fig.dpi):
            for t in times:
                scene.draw(float(t))
                writer.grab_frame()
                bar.update()
    except (subprocess.CalledProcessError, BrokenPipeError) as exc:
        # Ctrl-C reaches ffmpeg too (same process group): it stops, and the pipe or its exit status
        # says so after (or before) our own KeyboardInterrupt
        code = getattr(exc, "returncode", None) or getattr(writer._proc, "returncode", None)
        if _interrupted(exc) or code in (255, -2, 130):
            raise KeyboardInterrupt from None
        raise InvpendError(f"ffmpeg could not write {path.name} (exit status {code})") from None
    finally:
        log.setLevel(level)


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in ``exc``'s chain (the error happened while handling Ctrl-C)."""
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__context__
    return False


def _write_gif(scene: _Scene, times, path: Path, fps: float, bar) -> None:
    from PIL import Image

    canvas = scene.fig.canvas
    with tempfile.TemporaryDirectory(prefix="invpend-frames-") as tmp:
        files = []
        for k, t in enumerate(times):
            scene.draw(float(t))
            canvas.draw()
            frame = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
            name = Path(tmp) / f"{k:06d}.png"
            frame.convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT).save(name)
            files.append(name)
            bar.update()
        first = Image.open(files[0])
        rest = (Image.open(f) for f in files[1:])
        first.save(path, save_all=True, append_images=rest, duration=gif_delay_ms(fps), loop=0, optimize=False)
