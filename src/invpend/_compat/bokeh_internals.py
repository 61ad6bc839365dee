"""Every use of Bokeh's and Panel's private or internal API in invpend (the studio), each with a public fallback.

Written and measured against Bokeh 3.9 and Panel 1.9 (``benchmarks/bench_studio.py``, the
browser test's latency figures).  With ``INVPEND_NO_PATCHES=1`` each takes its fallback: the
page then works as Bokeh and Panel ship, slower by the few milliseconds each saves, never
differently.

- :func:`inline_patch_arrays`: a patch's arrays inside its JSON (Bokeh's ``patch_doc`` module's
  ``Serializer``);
- :func:`set_change_delay`: Panel's per-widget debounce (``widget._debounce``);
- :func:`wait_for_writes` and :func:`page_closed`: the server session's connections and their
  sockets' write lock (``_session``, ``_subscribed_connections``, ``_socket.write_lock``);
- :func:`paint_shim_script`: BokehJS 3.9 prototype patches, applied in the browser;
- :func:`quiet_closed_tabs`: a filter on Bokeh's websocket logger (public logging API, on an internal
  module's logger).
"""

from __future__ import annotations

import os

from . import patches_enabled

#: the BokehJS release line the paint shim was written and measured against (it checks this in the browser)
PAINT_SHIM_BOKEH = "3.9."


def inline_patch_arrays() -> bool:
    """Have this process's Bokeh server send a patch's arrays inside its JSON, not as binary frames.

    A Bokeh message goes out as a header, metadata and content frame, then two frames (a header and the
    bytes) for each array.  One linear-views patch, 13 arrays, was 29 frames, which the browser took one
    task each to receive: the last reached the page ~16 ms after the first, measured from the server's
    writes and the page's message events.  With the arrays in the content (base64, a third larger) a patch
    is three frames and arrives whole at once.  Only the server's document patches change; the page's first
    document and a notebook's comms are not touched.

    Bokeh gzips each inlined array (level 2 by default); here it is stored uncompressed unless
    ``BOKEH_COMPRESSION_LEVEL`` says otherwise: on a patch's float arrays level 2 saved 4 % of the bytes for
    1.8 ms of the server's time (and the page's inflating) per patch, on a page served to this machine.

    Fallback: with ``INVPEND_NO_PATCHES=1``, or on a Bokeh whose patch module is laid out otherwise,
    nothing is changed and the patches go as Bokeh sends them (one frame per array).

    Returns
    -------
    bool
        Whether Bokeh's patch module was found as this was written against (its ``Serializer`` taking
        ``deferred``) and patched; if not, nothing is changed.
    """
    if not patches_enabled():
        return False
    import functools
    import importlib
    import inspect

    try:  # another Bokeh's layout (moved or renamed modules): its patches go as it sends them
        from bokeh.core.serialization import Serializer

        # the module (``bokeh.protocol.messages.patch_doc`` as an attribute is the message class of that name)
        patch_doc = importlib.import_module("bokeh.protocol.messages.patch_doc")
    except ImportError:
        return False

    if getattr(patch_doc, "Serializer", None) is not Serializer:
        return isinstance(getattr(patch_doc, "Serializer", None), functools.partial)  # already done, or unknown
    if "deferred" not in inspect.signature(Serializer).parameters:
        return False
    patch_doc.Serializer = functools.partial(Serializer, deferred=False)
    os.environ.setdefault("BOKEH_COMPRESSION_LEVEL", "0")
    return True


class ClosedTabFilter:
    """A logging filter for Bokeh's websocket handler: a tab closed while a message was on its way is normal.

    Bokeh logs "Failed sending message as connection was closed" as a warning on every tab close during a
    redraw; everything else it logs passes.
    """

    def filter(self, record) -> bool:
        return "connection was closed" not in record.getMessage()


def quiet_closed_tabs() -> None:
    """Install :class:`ClosedTabFilter` on Bokeh's websocket logger (once).

    Not a patch (Python's logging API on the logger Bokeh names), so installed with the patches off too;
    it lives here because it names a Bokeh module's logger, which a Bokeh release may rename (then the
    filter sits on an unused logger and the warning shows again: nothing breaks).
    """
    import logging

    logger = logging.getLogger("bokeh.server.views.ws")
    if not any(isinstance(f, ClosedTabFilter) for f in logger.filters):
        logger.addFilter(ClosedTabFilter())


def set_change_delay(widget, ms: int) -> bool:
    """Have Panel process ``widget``'s changes from the browser after ``ms`` [ms] instead of its 50 ms.

    Panel holds each change for its debounce (50 ms) to coalesce bursts; the studio coalesces by itself
    (the changes that arrive while a redraw is queued share the next one), so the wait was a third of its
    redraw latency.  Fallback: Panel's own delay (a change is drawn 50 ms later).

    Parameters
    ----------
    widget : panel.widgets.Widget
        The widget.
    ms : int
        The delay [ms].

    Returns
    -------
    bool
        Whether the delay was set.
    """
    if not patches_enabled() or not hasattr(widget, "_debounce"):
        return False
    widget._debounce = ms
    return True


async def wait_for_writes(doc) -> None:
    """Wait until nothing is being written to ``doc``'s browser (the session's sockets' write locks are free).

    Bokeh writes a message frame by frame under each socket's write lock; a patch made while it is held
    is queued by Panel, which polls for the lock every 10 ms.  Waiting for the lock first has the next
    patch written the moment it is made.  Fallback: return at once (Panel's queue and poll).

    Parameters
    ----------
    doc : bokeh.document.Document
        A served document.
    """
    if not patches_enabled():
        return
    session = getattr(doc.session_context, "_session", None)
    for conn in list(getattr(session, "_subscribed_connections", ())):
        lock = getattr(getattr(conn, "_socket", None), "write_lock", None)
        if lock is not None:
            async with lock:  # first come, first served: after every frame already waiting for it
                pass


def page_closed(doc) -> bool:
    """Whether ``doc``'s page was closed (its session destroyed, or its session context gone).

    Fallback (public API only): the session context is gone.

    Parameters
    ----------
    doc : bokeh.document.Document
        A served document.

    Returns
    -------
    bool
        True once the page is closed.
    """
    context = doc.session_context
    if context is None:
        return True
    return patches_enabled() and bool(getattr(getattr(context, "_session", None), "destroyed", False))


def paint_shim_script() -> str:
    """The studio's BokehJS paint shim (its ``render`` script), or a script that does nothing when patches are off.

    Four redraw savings in BokehJS 3.9, applied once per page, only where ``Bokeh.version`` starts with
    :data:`PAINT_SHIM_BOKEH` and the internals are found (otherwise BokehJS runs as shipped; that is
    the fallback): a style sheet written only when its text changes, a visual's CSS values and a plot's
    font size read once per synchronous paint, and the glyph renderers' empty position elements not
    placed (see :class:`invpend.studio.app.BokehPaintShim`).

    Returns
    -------
    str
        The JavaScript.
    """
    if not patches_enabled():
        return "window.__invpend_paint_shim = false;"
    return _PAINT_SHIM_JS.replace("__VERSION__", PAINT_SHIM_BOKEH)


_PAINT_SHIM_JS = """
            if (window.__invpend_paint_shim || !window.Bokeh || !Bokeh.require) return;
            // only on the BokehJS it was written and measured against (3.9); other versions run as shipped
            if (!String(Bokeh.version || "").startsWith("__VERSION__")) return;
            window.__invpend_paint_shim = true;
            let dom = null, visual = null, plot = null;
            try {
              dom = Bokeh.require("core/dom");
              visual = Bokeh.require("core/visuals/visual");
              plot = Bokeh.require("models/plots/plot");
            } catch (e) { return; }
            const sheet = dom.InlineStyleSheet && dom.InlineStyleSheet.prototype;
            if (sheet && typeof sheet._update === "function" && sheet.hasOwnProperty("_update")) {
              const update = sheet._update;
              sheet._update = function (css) {
                if (this.el == null || this.el.textContent !== css) update.call(this, css);
              };
            }
            const vp = visual.VisualProperties && visual.VisualProperties.prototype;
            if (vp && typeof vp._get_css_value === "function") {
              const read = vp._get_css_value;
              vp._get_css_value = function (name) {
                if (this.__css == null) { this.__css = new Map(); queueMicrotask(() => { this.__css = null; }); }
                let v = this.__css.get(name);
                if (v === undefined) { v = read.call(this, name); this.__css.set(name, v); }
                return v;
              };
            }
            let glyph = null;
            try { glyph = Bokeh.require("models/renderers/glyph_renderer"); } catch (e) { glyph = null; }
            const gv = glyph && glyph.GlyphRendererView && glyph.GlyphRendererView.prototype;
            if (gv && typeof gv.update_position === "function") {
              gv.update_position = function () { this.position.replace(":host { display: none; }"); };
            }
            const pv = plot.PlotView && plot.PlotView.prototype;
            const font = pv && Object.getOwnPropertyDescriptor(pv, "base_font_size");
            if (font && typeof font.get === "function") {
              Object.defineProperty(pv, "base_font_size", {
                configurable: true,
                get() {
                  if (this.__font === undefined) {
                    this.__font = font.get.call(this);
                    queueMicrotask(() => { this.__font = undefined; });
                  }
                  return this.__font;
                },
              });
            }
"""
