"""Where a studio redraw's time goes in the browser: websocket frames, each plot's repaint, optionally a trace.

The browser test (tests/test_studio.py) reports the medians; this script shows
one change at a time: when the key press went out, when each message came
back (the linear views, then the run), when each plot repainted and for how
long, and the two latencies as the test defines them.  With ``--trace FILE``
it also records a DevTools performance trace (Chrome's JSON trace format,
opens in chrome://tracing or Perfetto) through Playwright's CDP session and
prints the renderer main thread's busiest tasks after each key press.

    .venv/bin/python benchmarks/studio_timeline.py [--changes 6] [--trace /tmp/studio-trace.json]

Needs the test extra (Playwright) and Debian's chromium, like the browser test;
everything stays on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests import test_studio as T  # noqa: E402  (the test's server, browser and timing helpers)

#: every websocket frame in and out, timed in the page
WS_HOOK = """
window.__ws = [];
const _WS = window.WebSocket;
window.WebSocket = function (...args) {
  const ws = new _WS(...args);
  const size = (d) => typeof d === 'string' ? d.length : (d.byteLength || d.size || 0);
  ws.addEventListener('message', (e) => window.__ws.push(['in', performance.now(), size(e.data)]));
  const send = ws.send.bind(ws);
  ws.send = (d) => { window.__ws.push(['out', performance.now(), size(d)]); return send(d); };
  return ws;
};
window.WebSocket.prototype = _WS.prototype;
Object.assign(window.WebSocket, {CONNECTING: 0, OPEN: 1, CLOSING: 2, CLOSED: 3});
"""

#: each plot's repaint: start, end, its group tag and title
PAINT_LOG = """() => {
  window.__plog = [];
  const {PlotView} = Bokeh.require("models/plots/plot");
  const repaint = PlotView.prototype.repaint;
  PlotView.prototype.repaint = function (...args) {
    const t = performance.now();
    const out = repaint.apply(this, args);
    const title = this.model.title ? this.model.title.text : "";
    window.__plog.push([t, performance.now(), (this.model.tags || []).join(","), title.slice(0, 28)]);
    return out;
  };
}"""

CATEGORIES = ["devtools.timeline", "disabled-by-default-devtools.timeline", "v8.execute", "blink.user_timing"]


def busiest_tasks(events: list, min_ms: float = 4.0) -> None:
    """Print the renderer main thread's tasks longer than ``min_ms`` after each key press, with what they did."""
    names = {(e["pid"], e["tid"]): e["args"]["name"] for e in events if e.get("name") == "thread_name"}
    count = collections.Counter((e.get("pid"), e.get("tid")) for e in events if e.get("ph") == "X")
    mains = [k for k, v in names.items() if v == "CrRendererMain"]
    if not mains:
        return
    main = max(mains, key=lambda k: count[k])
    xs = sorted(
        (e for e in events if (e.get("pid"), e.get("tid")) == main and e.get("ph") == "X" and "dur" in e),
        key=lambda e: e["ts"],
    )
    keys = [e["ts"] for e in xs if e["name"] == "EventDispatch" and e["args"].get("data", {}).get("type") == "keydown"]
    parts = ("FunctionCall", "UpdateLayoutTree", "Layout", "Paint", "Commit", "RunMicrotasks", "MinorGC")
    for n, k0 in enumerate(keys):
        k1 = keys[n + 1] if n + 1 < len(keys) else k0 + 1e6
        print(f"key press {n}: main-thread tasks over {min_ms:g} ms [ms after the key press, ms long]")
        for t in (e for e in xs if e["name"] == "RunTask" and k0 <= e["ts"] < k1 and e["dur"] >= min_ms * 1e3):
            inner = collections.Counter()
            for c in xs:
                if c["name"] in parts and t["ts"] <= c["ts"] and c["ts"] + c["dur"] <= t["ts"] + t["dur"]:
                    inner[c["name"]] += c["dur"] / 1e3
            what = ", ".join(f"{k} {v:.1f}" for k, v in inner.most_common(5))
            print(f"  {(t['ts'] - k0) / 1e3:7.1f} {t['dur'] / 1e3:6.1f}  {what}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=6)
    ap.add_argument("--trace", type=Path, help="also record a DevTools trace into this JSON file")
    args = ap.parse_args()
    with T.studio_server() as (base, _proc), T.browser_page(base) as (page, outside, errors):
        page.context.add_init_script(script=WS_HOOK)
        page.goto(base + "/?f_max=9&d_mag=3&d_start=1.5&d_width=0.05")
        page.wait_for_selector("#studio-design", timeout=30000)
        page.wait_for_function(T.WAIT_REV, arg=["nonlinear", 0, T.QUIET_MS], polling="raf", timeout=30000)
        page.evaluate(PAINT_LOG)
        handle = page.locator(".w-q1 .noUi-handle")
        for i in range(2):  # warm
            T._change(page, lambda i=i: handle.press("ArrowLeft" if i % 2 else "ArrowRight"))
        events: list = []
        cdp = None
        if args.trace:
            cdp = page.context.new_cdp_session(page)
            cdp.on("Tracing.dataCollected", lambda p: events.extend(p["value"]))
            cdp.send(
                "Tracing.start", {"traceConfig": {"includedCategories": CATEGORIES}, "transferMode": "ReportEvents"}
            )
        lat, seen, server, paints = [], [], [], collections.defaultdict(list)
        for i in range(args.changes):
            page.evaluate("() => { window.__ws = []; window.__plog = []; }")
            lat.append(T._change(page, lambda i=i: handle.press("ArrowLeft" if i % 2 else "ArrowRight"), server, seen))
            t0 = page.evaluate("() => window.__t0")
            ws = page.evaluate("() => window.__ws")
            big = [(round(t - t0), n) for d, t, n in ws if d == "in" and n > 4000]
            print(
                f"change {i}: linear views {lat[-1][0]:.0f} ms, run {lat[-1][1]:.0f} ms; markers seen "
                f"{seen[-1][0]:.0f} / {seen[-1][1]:.0f} ms; server {server[-1][0]:.0f} / {server[-1][1]:.0f} ms; "
                f"{sum(d == 'out' for d, _, _ in ws)} frames out, {len(ws)} in all; large frames in [ms, bytes]: {big}"
            )
            for a, b, tag, title in page.evaluate("() => window.__plog"):
                paints[title].append(b - a)
                print(f"    repaint {a - t0:6.1f} .. {b - t0:6.1f} ms ({b - a:4.1f} ms)  {tag:17s} {title}")
        if cdp is not None:
            done: list = []
            cdp.on("Tracing.tracingComplete", lambda p: done.append(1))
            cdp.send("Tracing.end")
            deadline = time.monotonic() + 30
            while not done and time.monotonic() < deadline:
                page.wait_for_timeout(100)
            args.trace.write_text(json.dumps({"traceEvents": events}))
            busiest_tasks(events)
            print(f"trace: {args.trace}")
        print(
            f"median of {len(lat)}: linear views {statistics.median(x for x, _ in lat):.0f} ms, run "
            f"{statistics.median(x for _, x in lat):.0f} ms; per-plot repaint medians [ms]: "
            + ", ".join(f"{k or '(bode phase)'} {statistics.median(v):.1f}" for k, v in paints.items())
        )
        print(
            f"1-min load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; errors {errors}; outside {outside}"
        )


if __name__ == "__main__":
    main()
