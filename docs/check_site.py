"""Checks of the built docs site; ``make docs`` runs this after Sphinx and fails on any finding.

    python docs/check_site.py docs/_build/html [--screenshots DIR] [--no-browser | --require-browser]

0. every public module of invpend has its page in the API reference;
1. every tutorial notebook executed: its page has cell outputs, figures among them, and no
   error output (myst-nb's ``nb_execution_raise_on_error`` already stops the build on one);
2. no link or resource in any built page points to a missing file or a missing anchor
   (every ``href``/``src`` resolved on disk; external links are listed, never fetched);
3. no built page asks for an http(s) resource to load (script, stylesheet, image, font,
   frame, ``url(...)`` in a style), and no CSS file of the site does;
4. headless Chromium (Playwright, Debian's /usr/bin/chromium) opens the home page, the
   tutorials, a derivation page with math, a gallery page and a search, served on
   127.0.0.1, with every request to any other address blocked and reported, and no console
   error; it saves screenshots of the home page and of tutorial 1.  Without Chromium (or
   Playwright) it says so in one line with the command that installs it and skips this check;
   the site stays built.  Only ``--require-browser`` makes a missing browser a failure.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import http.server
import re
import sys
import threading
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

TUTORIALS = ("tutorials/problem4.html", "tutorials/scenario-to-report.html", "tutorials/gym-and-studio.html")
# tag -> attributes whose URL the browser loads by itself (not a link the reader follows)
LOADED = {
    "script": ("src",),
    "img": ("src", "srcset"),
    "iframe": ("src",),
    "frame": ("src",),
    "embed": ("src",),
    "object": ("data",),
    "source": ("src", "srcset"),
    "video": ("src", "poster"),
    "audio": ("src",),
    "track": ("src",),
    "input": ("src",),
}
CHROMIUM = "/usr/bin/chromium"  # Debian's; Playwright is given it (its own browser download is not used)
LINK_LOADS = {"stylesheet", "icon", "preload", "prefetch", "modulepreload", "manifest", "apple-touch-icon", "shortcut"}
CSS_URL = re.compile(r"""url\(\s*['"]?\s*(https?:)?//""", re.I)
CSS_IMPORT = re.compile(r"""@import\s+['"]\s*(https?:)?//""", re.I)


class _Page(HTMLParser):
    """The ids of a page, the URLs it links to and the URLs it loads."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.links: list[str] = []
        self.loads: list[tuple[str, str]] = []  # (tag, url)
        self.styles: list[str] = []
        self._in_style = False
        self.classes: list[str] = []
        self._a_depth = 0
        self.unresolved: list[str] = []  # cross-references Sphinx could not resolve (rendered without a link)
        self._xref: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("id", "name") if tag == "a" else ("id",):
            if a.get(key):
                self.ids.add(a[key])
        if a.get("class"):
            self.classes.append(a["class"])
        if a.get("style"):
            self.styles.append(a["style"])
        if tag == "style":
            self._in_style = True
        if tag == "a":
            self._a_depth += 1
            if a.get("href") is not None:
                self.links.append(a["href"])
        if tag in ("code", "span") and "xref" in (a.get("class") or "").split() and self._a_depth == 0:
            self._xref = ""
        if tag == "link" and a.get("href"):
            rel = set((a.get("rel") or "").lower().split())
            if rel & LINK_LOADS:
                self.loads.append(("link", a["href"]))
            else:
                self.links.append(a["href"])
        for attr in LOADED.get(tag, ()):
            value = a.get(attr)
            if not value:
                continue
            urls = (
                [part.strip().split()[0] for part in value.split(",") if part.strip()] if attr == "srcset" else [value]
            )
            self.loads += [(tag, u) for u in urls]

    def handle_endtag(self, tag):
        if tag == "style":
            self._in_style = False
        if tag == "a":
            self._a_depth = max(0, self._a_depth - 1)
        if tag == "code" and self._xref is not None:
            self.unresolved.append(self._xref)
            self._xref = None

    def handle_data(self, data):
        if self._in_style:
            self.styles.append(data)
        if self._xref is not None:
            self._xref += data


def parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def _external(url: str) -> bool:
    return url.startswith("//") or urlsplit(url).scheme in ("http", "https")


def _skip(url: str) -> bool:
    return urlsplit(url).scheme in ("mailto", "javascript", "data", "tel") or url.strip() == ""


def built_pages(site: Path) -> list[Path]:
    """The site's pages (not the theme's template fragments that Sphinx copies into _static)."""
    return sorted(p for p in site.rglob("*.html") if p.relative_to(site).parts[0] != "_static")


def check_links(site: Path) -> tuple[list[str], set[str]]:
    """Links and loaded resources that point to a missing file or anchor; and the external links seen."""
    pages = {p: parse(p) for p in built_pages(site)}
    problems, external = [], set()
    for path, page in sorted(pages.items()):
        rel = path.relative_to(site)
        for url in page.links + [u for _, u in page.loads]:
            if _skip(url):
                continue
            if _external(url):
                external.add(url)
                continue
            parts = urlsplit(url)
            target = path if not parts.path else (path.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                problems.append(f"{rel}: link to a missing file: {url}")
                continue
            frag = unquote(parts.fragment)
            if frag and target.suffix == ".html":
                ids = pages[target].ids if target in pages else parse(target).ids
                if frag not in ids:
                    problems.append(f"{rel}: link to a missing anchor: {url}")
        # invpend's own names must resolve (Python's and other libraries' have no target offline)
        problems += [f"{rel}: unresolved cross-reference (no link): {x}" for x in page.unresolved if "invpend" in x]
    return problems, external


def check_no_network(site: Path) -> list[str]:
    """Every http(s) resource a built page or stylesheet would load."""
    problems = []
    for path in built_pages(site):
        page = parse(path)
        rel = path.relative_to(site)
        problems += [f"{rel}: <{tag}> loads {url}" for tag, url in page.loads if _external(url)]
        problems += [
            f"{rel}: a style loads from the network: {s.strip()[:120]}"
            for s in page.styles
            if CSS_URL.search(s) or CSS_IMPORT.search(s)
        ]
    for path in sorted(site.rglob("*.css")):
        text = path.read_text(encoding="utf-8", errors="replace")
        for m in list(CSS_URL.finditer(text)) + list(CSS_IMPORT.finditer(text)):
            problems.append(f"{path.relative_to(site)}: loads from the network: {text[m.start() : m.start() + 100]!r}")
    return problems


def check_api_pages(site: Path) -> list[str]:
    """Every public module of invpend (none of its dotted parts starting with ``_``) has its API page."""
    import pkgutil

    import invpend

    problems = []
    for mod in pkgutil.walk_packages(invpend.__path__, "invpend."):
        if any(part.startswith("_") for part in mod.name.split(".")):
            continue
        if not (site / "reference" / "api" / f"{mod.name}.html").exists():
            problems.append(f"reference/api/{mod.name}.html: the API page of a public module is missing")
    return problems


def check_notebooks(site: Path) -> list[str]:
    """Each tutorial page holds executed output (figures among it) and no error output."""
    problems = []
    for name in TUTORIALS:
        path = site / name
        if not path.exists():
            problems.append(f"{name}: missing (the tutorial was not built)")
            continue
        text = path.read_text(encoding="utf-8")
        page = parse(path)
        outputs = sum("cell_output" in c for c in page.classes)
        figures = len(re.findall(r'<img[^>]+src="[^"]*(?:\.png|data:image/)', text))
        if outputs == 0:
            problems.append(f"{name}: no cell output: the notebook was not executed")
        if figures == 0:
            problems.append(f"{name}: no figure in the cell outputs")
        if any("traceback" in c.split() or "error" in c.split() for c in page.classes):
            problems.append(f"{name}: a cell's output is an error")
    return problems


@contextlib.contextmanager
def serve(site: Path):
    """The site on http://127.0.0.1:PORT/ (a free port) while the block runs."""
    handler = functools.partial(_QuietHandler, directory=str(site))
    server = _Server(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


class _Server(http.server.ThreadingHTTPServer):
    def handle_error(self, request, client_address):  # the browser closed a connection early: not a fault
        if not isinstance(sys.exc_info()[1], ConnectionError):
            super().handle_error(request, client_address)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):
        pass


def missing_browser(chromium: str = CHROMIUM) -> str | None:
    """Why the browser check cannot run here (one line, with what to install), or None if it can."""
    import importlib.util

    if not Path(chromium).is_file():
        return f"the screenshot check needs Chromium at {chromium}: apt-get install chromium"
    if importlib.util.find_spec("playwright") is None:
        from invpend.extras import install_command

        return f"the screenshot check needs Playwright: {install_command('docs')}"
    return None


def browse(site: Path, shots: Path, chromium: str = CHROMIUM) -> list[str]:
    """Open pages in headless Chromium from a 127.0.0.1 server; block and report any other request;
    screenshots."""
    with serve(site) as base:
        return _browse(base, shots, chromium)


def _browse(base: str, shots: Path, chromium: str) -> list[str]:
    from playwright.sync_api import sync_playwright

    problems: list[str] = []
    shots.mkdir(parents=True, exist_ok=True)
    pages = [
        "index.html",
        *TUTORIALS,
        "reference/derivation.html",
        "guide/models.html",
        "gallery/index.html",
        "_generated/gallery/swing-up.html",
        "reference/api/invpend.params.html",
        "search.html",
    ]
    with sync_playwright() as pw:
        try:
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
        except Exception as exc:  # noqa: BLE001 - Playwright's own error: said in one line, not a traceback
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            return [f"Chromium at {chromium} did not start: {first}"]
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            blocked: list[str] = []

            def route(r):
                if r.request.url.startswith(base):
                    r.continue_()
                else:
                    blocked.append(r.request.url)
                    r.abort()

            page.route("**/*", route)
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            failed: list[str] = []
            page.on("requestfailed", lambda r: failed.append(r.url) if r.url.startswith(base) else None)
            page.on("response", lambda r: failed.append(f"{r.url} ({r.status})") if r.status >= 400 else None)
            for name in pages:
                blocked.clear()
                errors.clear()
                failed.clear()
                page.goto(base + name, wait_until="load")
                page.evaluate("() => (window.MathJax && MathJax.startup) ? MathJax.startup.promise : null")
                page.wait_for_timeout(150)
                if name == "index.html":
                    page.screenshot(path=str(shots / "home.png"))
                if name == TUTORIALS[0]:
                    page.screenshot(path=str(shots / "tutorial1-top.png"))
                    fig = page.locator(".cell_output img").first
                    fig.scroll_into_view_if_needed()
                    page.evaluate("() => window.scrollBy(0, -120)")
                    page.wait_for_timeout(100)
                    page.screenshot(path=str(shots / "tutorial1-figure.png"))
                if name == "reference/derivation.html":
                    if page.locator("mjx-container").count() == 0:
                        problems.append(f"{name}: MathJax rendered no formula")
                if name == "search.html":  # the offline search finds a page
                    page.goto(base + "search.html?q=swing-up", wait_until="load")
                    page.wait_for_selector("#search-results li", timeout=15000)
                problems += [f"{name}: asked for {u} (blocked)" for u in blocked]
                problems += [f"{name}: console error: {e}" for e in errors]
                problems += [f"{name}: failed to load {u}" for u in failed]
        finally:
            browser.close()
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("site", type=Path)
    ap.add_argument("--screenshots", type=Path, default=None)
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--no-browser", action="store_true", help="skip the browser check")
    which.add_argument(
        "--require-browser", action="store_true", help="fail when the browser check cannot run (no Chromium)"
    )
    ap.add_argument("--chromium", default=CHROMIUM, help=f"the Chromium executable (default {CHROMIUM})")
    ns = ap.parse_args(argv)
    site = ns.site.resolve()
    if not (site / "index.html").exists():
        print(f"check_site: {site} holds no built site", file=sys.stderr)
        return 2
    problems = check_notebooks(site) + check_api_pages(site)
    links, external = check_links(site)
    problems += links + check_no_network(site)
    n_pages = len(built_pages(site))
    print(f"check_site: {n_pages} pages; {len(external)} external links (not fetched)")
    if not ns.no_browser:
        why = missing_browser(ns.chromium)
        if why is None:
            problems += browse(site, ns.screenshots or site.parent / "screenshots", ns.chromium)
            print(f"check_site: screenshots in {ns.screenshots or site.parent / 'screenshots'}")
        elif ns.require_browser:
            problems.append(why)
        else:
            print(f"check_site: skipped: {why}; the site is built", file=sys.stderr)
    for p in problems:
        print(f"check_site: {p}", file=sys.stderr)
    print(f"check_site: {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
