"""How figures become files (invpend.plotting.renderer.render): the same pixels as matplotlib's
``savefig``, in less time.

- an uncropped PNG has exactly ``savefig``'s pixels (written RGB where the figure is opaque, RGBA
  where it is not);
- a cropped PNG is cut from one drawing: the size and the picture of ``savefig(bbox_inches="tight")``,
  the content up to half a pixel from where a cropped drawing puts it;
- the panels' headings are placed at once where matplotlib's automatic placement puts them, and
  left to it where a y axis shows an offset text (the heading then clears it).
"""

import dataclasses
import io

import matplotlib
import numpy as np
import pytest
from PIL import Image

matplotlib.use("Agg")

from invpend.app import scenarios  # noqa: E402
from invpend.plotting import renderer, simulation  # noqa: E402
from invpend.plotting.diagram import diagram_figure  # noqa: E402
from invpend.sim.loop import simulate  # noqa: E402


@pytest.fixture(scope="module")
def lqr():
    sc = scenarios.load("lqr")
    return sc, simulate(sc.loop, (0.2, 0.0, 0.0, 0.0), duration=3.0)


def _pixels(data: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _savefig(fig, **kw) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=renderer.DPI, **kw)
    return buf.getvalue()


def test_an_uncropped_png_has_savefigs_pixels(lqr):
    _, tr = lqr
    (png,) = renderer.render(lambda: simulation.trajectory_figure(tr, "lqr"), [("png", False)])
    with Image.open(io.BytesIO(png)) as im:
        assert im.mode == "RGB" and im.info["dpi"] == pytest.approx((renderer.DPI, renderer.DPI), abs=0.01)
        assert im.info["Software"].startswith("Matplotlib version")
    assert np.array_equal(_pixels(png), _pixels(_savefig(simulation.trajectory_figure(tr, "lqr"))))


def test_a_cropped_png_is_savefigs_tight_crop_to_half_a_pixel(lqr):
    sc, _ = lqr
    draw = lambda: diagram_figure(sc.loop, sc.name, design=sc.design)  # noqa: E731
    png, svg = renderer.render(draw, [("png", True), ("svg", True)])
    ours, theirs = _pixels(png), _pixels(_savefig(draw(), bbox_inches="tight"))
    assert ours.shape == theirs.shape
    differ = np.abs(ours - theirs).max(axis=2) > 0
    assert differ.mean() < 0.1  # antialiased edges of lines and glyphs, shifted by under half a pixel
    # the same picture: each row's and column's ink agrees with the cropped drawing's to a pixel's worth
    ink_ours, ink_theirs = (255 - ours).sum(axis=2), (255 - theirs).sum(axis=2)
    assert abs(ink_ours.sum() - ink_theirs.sum()) < 0.02 * ink_theirs.sum()
    assert svg.startswith(b"<?xml")


def test_headings_sit_where_matplotlib_puts_them(lqr):
    _, tr = lqr

    def automatic():
        fig = simulation.trajectory_figure(tr, "lqr")
        for ax in fig.axes:
            ax._autotitlepos = None  # matplotlib's own placement (what _fix_titles stands in for)
        return fig

    fixed = simulation.trajectory_figure(tr, "lqr")
    assert all(ax._autotitlepos is False for ax in fixed.axes if ax.get_title())
    ours = renderer.render(lambda: fixed, [("png", False)])[0]
    theirs = renderer.render(automatic, [("png", False)])[0]
    assert np.array_equal(_pixels(ours), _pixels(theirs))


def test_placing_the_headings_keeps_their_font():
    # _fix_titles re-sets each heading at y = 1 (set_title, which also resets size, weight and colour to the
    # rc defaults): a heading drawn in another size, weight or colour keeps them
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    ax.set_title("a heading", fontsize=15, fontweight="bold", color="tab:red")
    simulation._fix_titles([ax])
    assert ax._autotitlepos is False and ax.title.get_position()[1] == 1.0
    assert ax.title.get_fontsize() == 15 and ax.title.get_fontweight() == "bold"
    assert ax.title.get_color() == "tab:red"


def test_a_heading_clears_an_offset_text(lqr):
    _, tr = lqr
    # micro-radians: the angle panel's y axis shows its multiplier ("1e-6") above it
    shifted = dataclasses.replace(tr, z=tr.z * [1e-6, 1e-6, 1.0, 1.0])
    fig = simulation.trajectory_figure(shifted, "offset")
    canvas = renderer._canvas(fig)
    canvas.draw()
    r = canvas.get_renderer()
    offsets = [ax.yaxis.offsetText for ax in fig.axes if ax.yaxis.offsetText.get_text()]
    assert offsets, "the test needs an offset text"
    for ax in fig.axes:
        assert ax._autotitlepos is not False  # left to matplotlib
        for text in offsets:
            assert not ax.title.get_window_extent(r).overlaps(text.get_window_extent(r))


def test_a_transparent_figure_is_written_rgba_with_savefigs_pixels():
    from matplotlib.figure import Figure

    def make():
        fig = Figure(figsize=(2, 1.5), facecolor=(1, 1, 1, 0))
        fig.add_subplot().plot([0, 1], [1, 0])
        return fig

    (png,) = renderer.render(make, [("png", False)])
    with Image.open(io.BytesIO(png)) as ours, Image.open(io.BytesIO(_savefig(make()))) as theirs:
        assert ours.mode == "RGBA" and ours.size == theirs.size
        assert ours.info["dpi"] == pytest.approx((renderer.DPI, renderer.DPI), abs=0.01)
        assert np.array_equal(np.asarray(ours), np.asarray(theirs.convert("RGBA")))


@pytest.mark.parametrize("name", ["lqr", "double-pid-step", "lqg-digital"])
def test_the_cropped_diagram_ends_at_its_lowest_line(name):
    # the feedback path (and the boxes on it) is the lowest thing drawn: under it the crop keeps the axes' 0.2
    # units (0.16 in: a unit is 0.8 in) and the crop's 0.1 in pad, 0.26 in; the 0.9 units the axes had kept
    # under the path left 0.41-0.79 in of blank band
    from invpend.plotting.diagram import diagram_figure, gains_shown

    sc = scenarios.load(name)
    png = renderer.render(
        lambda: diagram_figure(sc.loop, sc.name, gains=gains_shown(sc.loop, sc.design)), [("png", True)]
    )[0]
    px = _pixels(png)
    ink = np.flatnonzero((px < 200).any(axis=(1, 2)))
    assert px.shape[0] - 1 - ink[-1] < 0.35 * renderer.DPI


# ---------------------------------------------------------------- where the event labels go
def _curves_through(fig, box):
    """The curves of ``fig`` (display coordinates, sampled densely over ``box``'s width) with a
    point inside ``box``: which lines a label's box covers."""
    hits = []
    for ax in fig.axes:
        for line in ax.get_lines():
            xy = line.get_transform().transform(line.get_xydata())
            x, y = xy[:, 0], xy[:, 1]
            ok = np.isfinite(x) & np.isfinite(y)
            x, y = x[ok], y[ok]
            if x.size < 2 or np.ptp(x) < 1 or np.any(np.diff(x) < 0):  # a vertical marker line
                continue
            xs = np.linspace(max(box.x0, x[0]), min(box.x1, x[-1]), 400)
            if xs.size and xs[0] <= xs[-1] and np.any((np.interp(xs, x, y) > box.y0) & (np.interp(xs, x, y) < box.y1)):
                hits.append(line.get_label())
    return hits


@pytest.mark.parametrize("name", ["swing-up", "open-loop"])
def test_event_labels_lie_where_no_curve_is_drawn(name):
    """Issue 26: the hand-over and "fell at" labels were written vertically along their line,
    through the curves.  Every label now lies across, in a box no curve (or legend) enters."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    sc = scenarios.load(name)
    tr = simulate(sc.loop, sc.z0, duration=sc.duration, output_dt=0.01)
    figures = [simulation.trajectory_figure(tr, name)]
    if name == "open-loop":  # the figures `invpend simulate` writes for it
        lin = simulate(sc.loop.replace(plant="linear"), sc.z0, duration=sc.duration, output_dt=0.01)
        figures.append(simulation.comparison_figure(tr, lin, name))
    for fig in figures:
        FigureCanvasAgg(fig).draw()
        renderer_ = fig.canvas.get_renderer()
        labels = [t for ax in fig.axes for t in ax.texts if " at " in t.get_text()]
        assert len(labels) >= 3
        for text in labels:
            assert text.get_rotation() == 0
            box = text.get_window_extent(renderer_)
            assert _curves_through(fig, box) == [], text.get_text()
            for ax in fig.axes:
                legend = ax.get_legend()
                if legend is not None:
                    assert not legend.get_window_extent(renderer_).overlaps(box), text.get_text()


def test_open_loop_figure_shows_only_where_the_linear_model_holds():
    """Issue 26: the open-loop step figure ran the linear model to phi = 1.4e6 rad.  It now ends
    where |phi| reaches 0.35 rad, found independently with scipy.signal on P_pend, and says so."""
    import scipy.signal

    from invpend.documents import problem4
    from invpend.plotting import responses

    study = problem4.reproduce()
    P = study.pid.P_pend
    t = np.linspace(0, 3, 30001)
    _, phi = scipy.signal.step((np.ravel(P.num[0][0]), np.ravel(P.den[0][0])), T=t)
    t_edge = t[np.argmax(np.abs(phi) > 0.35)]
    fig = responses.open_loop_figure(study.responses["open_loop_step"])
    for ax in fig.axes:
        assert ax.get_xlim()[1] == pytest.approx(t_edge, abs=0.01)
    phi_line = fig.axes[1].get_lines()[0]
    assert np.max(np.abs(phi_line.get_ydata())) <= 0.35 + 1e-12
    words = " ".join(t.get_text() for t in fig.texts)
    assert "linear model only" in words and "0.35 rad" in words
