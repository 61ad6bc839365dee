"""Frames of the cart-pole drawn straight into a numpy raster (no matplotlib,
no per-frame figure): a few hundred microseconds a frame
(``benchmarks/bench_envs.py`` measures it against the step time).

The frame shows the track with its ends, the cart, the pendulum drawn to its
full length 2 l (l is pivot to centre of mass), and a bar under the track for
the force (green for +x, red for -x, full width = the force limit).
"""

from __future__ import annotations

import math

import numpy as np

from ..extras import install_command

_WHITE = np.array([255, 255, 255], dtype=np.uint8)
_TRACK = np.array([90, 90, 90], dtype=np.float32)
_CART = np.array([40, 40, 48], dtype=np.float32)
_POLE = np.array([202, 152, 101], dtype=np.float32)
_PIVOT = np.array([129, 132, 203], dtype=np.float32)
_PUSH = (np.array([60, 160, 60], dtype=np.uint8), np.array([200, 60, 60], dtype=np.uint8))


class Renderer:
    """Draws frames of width x height pixels for a track of +-``x_limit`` [m]
    and a pendulum of centre-of-mass distance ``l`` [m].

    Parameters
    ----------
    x_limit : float
        Track half-length [m] (inf: no end stops drawn).
    l : float
        Pivot to the pendulum's centre of mass [m]; the pole is drawn 2 l long.
    hanging : bool
        Leave room below the pivot (a swing-up task).
    width, height : int
        Frame size [pixels].
    """

    def __init__(self, *, x_limit: float, l: float, hanging: bool, width: int = 600, height: int = 400):  # noqa: E741
        self.width, self.height = width, height
        half_world = (x_limit if math.isfinite(x_limit) else 2.4) + 2.2 * l
        self.scale = min(width / (2.1 * half_world), 0.42 * height / (2 * l))
        self.pivot_row = height * (0.5 if hanging else 0.66)
        self.pole_px = 2 * l * self.scale
        self.cart_w = max(24.0, min(60.0, 0.5 * self.pole_px))
        self.cart_h = 0.6 * self.cart_w
        self.pole_half_width = max(2.5, 0.06 * self.cart_w)
        bg = np.empty((height, width, 3), dtype=np.uint8)
        bg[:] = _WHITE
        track = int(round(self.pivot_row + self.cart_h))
        bg[track : track + 2, :] = _TRACK.astype(np.uint8)
        if math.isfinite(x_limit):
            for end in (-x_limit, x_limit):
                col = int(round(self._col(end)))
                bg[track - int(self.cart_h) : track + 2, max(col - 2, 0) : col + 2] = _TRACK.astype(np.uint8)
        self._bar_row = track + 10
        self._background = bg

    def _col(self, x: float) -> float:
        return self.width / 2 + x * self.scale

    def _blend(self, img, r0, r1, c0, c1, alpha, colour):
        r0, c0 = max(r0, 0), max(c0, 0)
        r1, c1 = min(r1, self.height), min(c1, self.width)
        if r1 <= r0 or c1 <= c0:
            return
        a = alpha(
            np.arange(r0, r1, dtype=np.float32)[:, None] + 0.5, np.arange(c0, c1, dtype=np.float32)[None, :] + 0.5
        )
        patch = img[r0:r1, c0:c1].astype(np.float32)
        patch += a[..., None] * (colour - patch)
        img[r0:r1, c0:c1] = patch.astype(np.uint8)

    def frame(self, x: float, theta: float, force: float = 0.0, max_force: float = 1.0) -> np.ndarray:
        """An (height, width, 3) uint8 RGB frame; ``theta`` [rad] from upright,
        positive leaning towards +x (drawn to the right).

        Parameters
        ----------
        x : float
            Cart position [m].
        theta : float
            Pendulum angle [rad] (problem4 convention).
        force : float
            The force applied [N], drawn as a bar.
        max_force : float
            The force limit [N] (the bar's full length).

        Returns
        -------
        ndarray, shape (height, width, 3)
            The frame, uint8 RGB.
        """
        img = self._background.copy()
        cx, cy = self._col(x), self.pivot_row
        # force bar
        if max_force > 0 and force != 0:
            w = int(round(min(abs(force) / max_force, 1.0) * self.cart_w * 1.5))
            c = int(round(cx))
            lo, hi = (c, c + w) if force > 0 else (c - w, c)
            img[self._bar_row : self._bar_row + 4, max(lo, 0) : max(min(hi, self.width), 0)] = _PUSH[force < 0]
        # cart
        hw, hh = self.cart_w / 2, self.cart_h / 2
        # the cart: an axis-aligned box, filled (the pivot sits on its top, the cart on the track)
        c0, c1 = max(int(round(cx - hw)), 0), min(int(round(cx + hw)), self.width)
        if c1 > c0:
            img[int(round(cy)) : int(round(cy + 2 * hh)), c0:c1] = _CART.astype(np.uint8)
        # pole: a thick anti-aliased segment from the pivot to the tip
        tx, ty = cx + self.pole_px * math.sin(theta), cy - self.pole_px * math.cos(theta)
        w = self.pole_half_width
        dx, dy = tx - cx, ty - cy
        length2 = dx * dx + dy * dy

        def pole(r, c):
            s = np.clip(((c - cx) * dx + (r - cy) * dy) / length2, 0.0, 1.0)
            dist = np.hypot(c - (cx + s * dx), r - (cy + s * dy))
            return np.clip(w + 0.5 - dist, 0, 1)

        pad = int(w) + 2
        self._blend(
            img,
            int(min(cy, ty)) - pad,
            int(max(cy, ty)) + pad,
            int(min(cx, tx)) - pad,
            int(max(cx, tx)) + pad,
            pole,
            _POLE,
        )
        rad = w + 1.5
        self._blend(
            img,
            int(cy - rad) - 1,
            int(cy + rad) + 2,
            int(cx - rad) - 1,
            int(cx + rad) + 2,
            lambda r, c: np.clip(rad + 0.5 - np.hypot(c - cx, r - cy), 0, 1),
            _PIVOT,
        )
        return img


class Window:
    """A pygame window showing frames at the environment's rate (render_mode "human").

    Parameters
    ----------
    width, height : int
        Window size [pixels].
    fps : float
        Frames per second [Hz].
    title : str
        Window title.
    """

    def __init__(self, width: int, height: int, fps: float, title: str):
        try:
            import pygame
        except ImportError:
            raise ModuleNotFoundError(
                f"render_mode='human' needs pygame: {install_command('gym')} (or pip install pygame)"
            ) from None
        self._pg = pygame
        pygame.display.init()
        self.screen = pygame.display.set_mode((width, height))
        pygame.display.set_caption(title)
        self.clock = pygame.time.Clock()
        self.fps = fps

    def show(self, frame: np.ndarray) -> None:
        """Show a frame and wait for the next frame time.

        Parameters
        ----------
        frame : ndarray, shape (height, width, 3)
            A uint8 RGB frame.
        """
        pg = self._pg
        surf = pg.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2)))
        self.screen.blit(surf, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self.clock.tick(self.fps)

    def close(self) -> None:
        """Close the window."""
        self._pg.display.quit()
