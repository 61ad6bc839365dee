"""The docs site's checks (docs/check_site.py, run by ``make docs``) find what they are for.

A small hand-made site with one of each fault; the real site is checked by ``make docs``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from .conftest import require

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def check():
    spec = importlib.util.spec_from_file_location("check_site", ROOT / "docs" / "check_site.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _site(tmp_path: Path, pages: dict[str, str]) -> Path:
    for name, body in pages.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"<html><head></head><body>{body}</body></html>", encoding="utf-8")
    return tmp_path


def test_links_to_missing_pages_and_anchors_are_found(check, tmp_path):
    site = _site(
        tmp_path,
        {
            "index.html": '<a href="guide/a.html#intro">ok</a> <a href="guide/a.html#nowhere">bad anchor</a>'
            ' <a href="missing.html">bad page</a> <a href="#top">self</a> <span id="top"></span>'
            ' <a href="https://example.org/">external, not fetched</a> <img src="_static/gone.png">',
            "guide/a.html": '<h1 id="intro">A</h1><a href="../index.html#top">back</a>',
        },
    )
    problems, external = check.check_links(site)
    assert sorted(problems) == [
        "index.html: link to a missing anchor: guide/a.html#nowhere",
        "index.html: link to a missing file: _static/gone.png",
        "index.html: link to a missing file: missing.html",
    ]
    assert external == {"https://example.org/"}


def test_unresolved_invpend_cross_references_are_found(check, tmp_path):
    site = _site(
        tmp_path,
        {
            "index.html": '<a class="reference internal" href="index.html"><code class="xref py py-func">'
            'invpend.ok</code></a> <code class="xref py py-func">invpend.sim.gone</code>'
            ' <code class="xref py py-class">object</code>'
        },
    )
    problems, _ = check.check_links(site)
    assert problems == ["index.html: unresolved cross-reference (no link): invpend.sim.gone"]


def test_resources_from_the_network_are_found(check, tmp_path):
    site = _site(
        tmp_path,
        {
            "index.html": '<script src="https://cdn.example.org/x.js"></script>'
            '<link rel="stylesheet" href="//fonts.example.org/css">'
            '<link rel="canonical" href="https://example.org/docs/">'  # a link, not loaded
            '<img srcset="a.png 1x, http://example.org/b.png 2x">'
            "<div style=\"background: url('https://example.org/bg.png')\"></div>"
            '<script src="_static/local.js"></script>',
            "_static/theme.css": "",
        },
    )
    (site / "_static" / "theme.css").write_text("@font-face { src: url(https://fonts.example.org/f.woff2); }")
    problems = check.check_no_network(site)
    assert len(problems) == 5, problems
    assert any("cdn.example.org/x.js" in p for p in problems)
    assert any("fonts.example.org/css" in p for p in problems)
    assert any("b.png" in p for p in problems)
    assert any("bg.png" in p for p in problems)
    assert any("theme.css" in p for p in problems)


def test_a_notebook_page_without_outputs_or_with_an_error_is_found(check, tmp_path):
    ok = '<div class="cell_output docutils container"><img src="../_images/fig.png"></div>'
    site = _site(
        tmp_path,
        {
            check.TUTORIALS[0]: ok,
            check.TUTORIALS[1]: '<div class="cell docutils container">no outputs</div>',
            check.TUTORIALS[2]: ok + '<div class="output traceback highlight-ipythontb">Error</div>',
        },
    )
    problems = check.check_notebooks(site)
    assert any(p.startswith(check.TUTORIALS[1]) and "not executed" in p for p in problems)
    assert any(p.startswith(check.TUTORIALS[2]) and "error" in p for p in problems)
    assert not any(p.startswith(check.TUTORIALS[0]) for p in problems)


def _quiet_site(check, monkeypatch, tmp_path: Path) -> Path:
    """A site every other check passes, so that only the browser check decides."""
    site = _site(tmp_path / "html", {"index.html": "<h1 id='top'>home</h1>"})
    monkeypatch.setattr(check, "check_notebooks", lambda site: [])
    monkeypatch.setattr(check, "check_api_pages", lambda site: [])
    return site


def test_without_chromium_the_screenshot_check_is_one_line_and_the_site_stays(check, monkeypatch, tmp_path, capsys):
    site = _quiet_site(check, monkeypatch, tmp_path)
    missing = str(tmp_path / "no-chromium")
    assert check.missing_browser(missing) == (
        f"the screenshot check needs Chromium at {missing}: apt-get install chromium"
    )
    assert check.main([str(site), "--chromium", missing, "--screenshots", str(tmp_path / "shots")]) == 0
    out, err = capsys.readouterr()
    why = f"the screenshot check needs Chromium at {missing}: apt-get install chromium"
    assert err == f"check_site: skipped: {why}; the site is built\n"
    assert "Traceback" not in out + err and "check_site: 0 problems" in out
    assert (site / "index.html").exists() and not (tmp_path / "shots").exists()


def test_asked_for_the_screenshot_check_fails_without_chromium(check, monkeypatch, tmp_path, capsys):
    site = _quiet_site(check, monkeypatch, tmp_path)
    missing = str(tmp_path / "no-chromium")
    assert check.main([str(site), "--chromium", missing, "--require-browser"]) == 1
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        f"check_site: the screenshot check needs Chromium at {missing}: apt-get install chromium"
    ]
    assert "check_site: 1 problems" in out and "Traceback" not in out + err


def test_a_chromium_that_does_not_start_is_one_problem_not_a_traceback(check, tmp_path):
    require("playwright")
    fake = tmp_path / "chromium"
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    site = _site(tmp_path / "html", {"index.html": "<h1>home</h1>"})
    problems = check.browse(site, tmp_path / "shots", str(fake))
    assert len(problems) == 1 and problems[0].startswith(f"Chromium at {fake} did not start: ")
