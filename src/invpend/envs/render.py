"""Frames of the cart-pole drawn straight into a numpy raster (no matplotlib,
no per-frame figure, no pygame): a few hundred microseconds a frame
(``benchmarks/bench_envs.py`` measures it against the step time and pygame's).
In the compatibility mode (:class:`GymnasiumRenderer`) the frame is Gymnasium's picture.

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


class GymnasiumRenderer:
    """Gymnasium's ``CartPoleEnv`` picture (its ``render``), drawn in numpy: the environments'
    compatibility mode renders what Gymnasium renders.

    A black 50 x 30 cart whose top is 100 pixels above the frame's bottom edge, a 10-pixel-wide
    pole 2 l long (scale: the track's +-``x_limit`` spans the width), the axle, and the track line;
    each drawn by the rules of SDL_gfx, the library pygame's ``gfxdraw`` calls: polygon vertices
    truncated to integers and filled by its scan lines (the fixed-point intersections and their
    rounding), the pole's outline anti-aliased (Wu lines, blended), the axle a midpoint-circle fill.
    ``tests/test_render_pygame.py`` compares the frames with Gymnasium's own.

    Parameters
    ----------
    x_limit : float
        Track half-length [m] (Gymnasium's ``x_threshold``, 2.4).
    l : float
        Pivot to the pendulum's centre of mass [m] (Gymnasium's ``length``, 0.5).
    width, height : int
        Frame size [pixels].
    """

    def __init__(self, *, x_limit: float, l: float, width: int = 600, height: int = 400):  # noqa: E741
        self.width, self.height = width, height
        self.scale = width / (2 * x_limit)
        self.pole_px = self.scale * (2 * l)
        bg = np.empty((height, width, 3), dtype=np.uint8)
        bg[:] = _WHITE
        self._background = bg

    def frame(self, x: float, theta: float, force: float = 0.0, max_force: float = 1.0) -> np.ndarray:
        """An (height, width, 3) uint8 RGB frame of cart position ``x`` [m] and angle ``theta``
        [rad] from upright (positive towards +x), as Gymnasium's ``render`` draws it.

        Parameters
        ----------
        x : float
            Cart position [m].
        theta : float
            Pendulum angle [rad] (problem4 convention: Gymnasium's own angle).
        force : float
            The force applied [N]: not drawn (Gymnasium draws no force bar), :class:`Renderer`'s argument.
        max_force : float
            The force limit [N]: not drawn either.

        Returns
        -------
        ndarray, shape (height, width, 3)
            The frame, uint8 RGB.
        """
        img = self._background.copy()  # drawn with y up (Gymnasium's surface), flipped at the end
        cartx, carty, axle = x * self.scale + self.width / 2.0, 100, 30 / 4.0
        _fill_polygon(img, [(cartx - 25.0, carty - 15.0), (cartx - 25.0, carty + 15.0), (cartx + 25.0, carty + 15.0),
                            (cartx + 25.0, carty - 15.0)], (0, 0, 0))  # fmt: skip
        c, s = math.cos(-theta), math.sin(-theta)
        corners = ((-5.0, -5.0), (-5.0, self.pole_px - 5.0), (5.0, self.pole_px - 5.0), (5.0, -5.0))
        pole = [(px * c - py * s + cartx, px * s + py * c + carty + axle) for px, py in corners]
        _aa_outline(img, pole, _POLE)
        _fill_polygon(img, pole, (202, 152, 101))
        _aa_ring(img, int(cartx), int(carty + axle), 5, _PIVOT)
        _fill_circle(img, int(cartx), int(carty + axle), 5, (129, 132, 203))
        img[carty, :] = 0
        return img[::-1]


def _fill_polygon(img, points, colour) -> None:
    """SDL_gfx's ``filledPolygon``: the vertices truncated to integers, every scan line y from the
    lowest to the highest vertex filled between its edges' fixed-point (16.16) crossings, each
    edge taken on [y1, y2) (and the last line on (y1, y2]), the ends rounded inwards."""
    vx = np.array([int(px) for px, _ in points], dtype=np.int64)
    vy = np.array([int(py) for _, py in points], dtype=np.int64)
    y = np.arange(vy.min(), vy.max() + 1, dtype=np.int64)[:, None]
    a, b = np.roll(np.arange(vx.size), 1), np.arange(vx.size)  # edge i: vertex i - 1 to vertex i
    up = vy[a] < vy[b]
    y1, y2 = np.where(up, vy[a], vy[b]), np.where(up, vy[b], vy[a])
    x1, x2 = np.where(up, vx[a], vx[b]), np.where(up, vx[b], vx[a])
    span = y2 - y1
    on = (span != 0) & (((y >= y1) & (y < y2)) | ((y == vy.max()) & (y > y1) & (y <= y2)))
    cross = (65536 * (y - y1)) // np.where(span == 0, 1, span) * (x2 - x1) + 65536 * x1
    cross = np.sort(np.where(on, cross, np.iinfo(np.int64).max), axis=1)
    rows = np.count_nonzero(on, axis=1) >= 2  # a convex polygon: two crossings on each line it covers
    xa, xb = cross[:, 0] + 1, cross[:, 1] - 1
    xa = (xa >> 16) + ((xa & 32768) >> 15)
    xb = (xb >> 16) + ((xb & 32768) >> 15)
    h, w = img.shape[:2]
    inside = rows & (y[:, 0] >= 0) & (y[:, 0] < h)
    cols = np.arange(w)
    spans = (cols >= xa[inside, None]) & (cols <= xb[inside, None])
    band = img[y[inside, 0]]  # the rows it covers (a copy: fancy indexing), written back filled
    band[spans] = colour
    img[y[inside, 0]] = band


def _aa_outline(img, points, colour) -> None:
    """The anti-aliased outline (Wu lines between the integer vertices): along each edge's major
    axis, the two pixels straddling the line blended by their distance to it."""
    h, w = img.shape[:2]
    v = [(int(px), int(py)) for px, py in points]
    for (x0, y0), (x1, y1) in zip(v, v[1:] + v[:1]):
        dx, dy = x1 - x0, y1 - y0
        n = max(abs(dx), abs(dy))
        if n == 0:
            continue
        t = np.arange(n + 1)
        major = x0 + np.sign(dx) * t if abs(dx) >= abs(dy) else y0 + np.sign(dy) * t
        minor = (y0 + dy * t / abs(dx)) if abs(dx) >= abs(dy) else (x0 + dx * t / abs(dy))
        base = np.floor(minor).astype(np.int64)
        frac = (np.floor((minor - base) * 256.0).astype(np.int64)) & 255  # 8-bit weights, as SDL_gfx
        for off, wgt in ((0, 255 - frac), (1, frac)):
            mi = base + off
            xs, ys = (major, mi) if abs(dx) >= abs(dy) else (mi, major)
            keep = (wgt > 0) & (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
            xs, ys, alpha = xs[keep], ys[keep], ((255 * wgt[keep]) >> 8)[:, None]
            px = img[ys, xs].astype(np.int64)
            img[ys, xs] = (px + (((np.asarray(colour, dtype=np.int64) - px) * alpha) >> 8)).astype(np.uint8)


def _aa_ring(img, x: int, y: int, r: int, colour) -> None:
    """The anti-aliased circle of radius ``r`` around the pixel (x, y): each pixel whose centre lies
    within half a pixel of the circle blended by its distance to it (the disk filled over it after)."""
    h, w = img.shape[:2]
    r0, r1, c0, c1 = max(y - r - 1, 0), min(y + r + 2, h), max(x - r - 1, 0), min(x + r + 2, w)
    if r1 <= r0 or c1 <= c0:
        return
    rows, cols = np.arange(r0, r1)[:, None], np.arange(c0, c1)[None, :]
    off = np.abs(np.hypot(cols - x, rows - y) - r)
    wgt = np.where(off < 0.5, 1.0 - off, 0.0).astype(np.float32)[..., None]
    patch = img[r0:r1, c0:c1].astype(np.float32)
    img[r0:r1, c0:c1] = (patch + wgt * (colour - patch) + 0.5).astype(np.uint8)


def _fill_circle(img, x: int, y: int, r: int, colour) -> None:
    """SDL_gfx's ``filledCircle``: the midpoint circle's horizontal spans."""
    h, w = img.shape[:2]

    def span(xa, xb, yy):
        if 0 <= yy < h:
            lo, hi = max(min(xa, xb), 0), min(max(xa, xb), w - 1)
            if hi >= lo:
                img[yy, lo : hi + 1] = colour

    cx, cy, ocx, ocy = 0, r, None, None
    df, d_e, d_se = 1 - r, 3, 5 - 2 * r
    while cx <= cy:
        if ocy != cy:
            for yy in {y + cy, y - cy}:
                span(x - cx, x + cx, yy)
            ocy = cy
        if ocx != cx:
            if cx != cy:
                for yy in {y - cx, y + cx}:
                    span(x - cy, x + cy, yy)
            ocx = cx
        if df < 0:
            df, d_e, d_se = df + d_e, d_e + 2, d_se + 2
        else:
            df, d_e, d_se, cy = df + d_se, d_e + 2, d_se + 4, cy - 1
        cx += 1


def make_renderer(config, *, l: float) -> Renderer | GymnasiumRenderer:  # noqa: E741
    """The renderer of an environment: Gymnasium's picture in its compatibility mode (task
    ``gymnasium``), else :class:`Renderer`'s.

    Parameters
    ----------
    config : EnvConfig
        The environment's configuration (its task and track half-length ``x_limit`` [m]).
    l : float
        Pivot to the pendulum's centre of mass [m].

    Returns
    -------
    Renderer or GymnasiumRenderer
        Its ``frame(x, theta, force, max_force)`` draws a frame.
    """
    if config.task == "gymnasium":
        return GymnasiumRenderer(x_limit=config.x_limit, l=l)
    return Renderer(x_limit=config.x_limit, l=l, hanging=config.task == "swingup")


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
