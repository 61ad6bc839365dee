"""The report: self-contained HTML (checked in headless Chromium when it is installed) and a Markdown twin."""

import json
import re
import shutil
import subprocess

import pytest
from PIL import Image

from invpend.cli import main
from invpend.documents import report

from .conftest import CHROMIUM_FLAGS, unavailable


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "out"
    report.write(out, ["lqr"], quiet=True)
    return out


def test_files_and_contents(written):
    html = (written / "report.html").read_text(encoding="utf-8")
    md = (written / "report.md").read_text(encoding="utf-8")
    for text in (
        "Parameters and conventions",
        "Derivation",
        "Linear models",
        "LQR",
        "PID on the angle",
        "Double PID",
        "Nonlinear closed loops",
        "What the seeds get wrong",
        "E001-7",
    ):
        assert text in html and text in md
    # the LQR gain of the friction model, computed independently with scipy's Riccati solver
    import numpy as np
    from scipy.linalg import solve_continuous_are

    from invpend.models import linear
    from invpend.params import PRESETS

    sys = linear.linearize(PRESETS["problem4"])
    K = (sys.B.T @ solve_continuous_are(sys.A, sys.B, np.eye(4), np.eye(1)))[0]
    assert f"{K[0]:.6g}" in html and f"{K[3]:.6g}" in html
    assert "<table>" in html and html.count("<img") == html.count("data:image/png;base64,")
    # nothing refers to anything outside the file
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", html)
    assert "<script" not in html and "<link" not in html
    for name in re.findall(r"\]\(report_files/([^)]+)\)", md):
        with Image.open(written / "report_files" / name) as im:
            assert im.format == "PNG"


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); }).length;
  var net = performance.getEntriesByType('resource').map(function (e) { return e.name; })
    .filter(function (n) { return n.indexOf('data:') !== 0; });
  document.body.setAttribute('data-check', JSON.stringify({images: imgs.length, broken: broken, network: net}));
});
</script>"""

FLAGS = [*CHROMIUM_FLAGS, "--hide-scrollbars"]


def test_html_in_headless_chromium(written, tmp_path):
    exe = _chromium()
    if exe is None:
        unavailable("no Chromium on this machine (Debian's chromium package): the browser check is skipped")
    html = (written / "report.html").read_text(encoding="utf-8")
    probe = tmp_path / "probe.html"
    probe.write_text(html.replace("</body>", CHECK + "</body>"), encoding="utf-8")
    flags = [*FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(
        [exe, *flags, "--virtual-time-budget=15000", "--dump-dom", probe.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    m = re.search(r"data-check=\"([^\"]*)\"", dom)
    assert m, "the page did not finish loading"
    check = json.loads(m.group(1).replace("&quot;", '"'))
    assert check["images"] == html.count("<img") and check["images"] > 20
    assert check["broken"] == 0
    assert check["network"] == []
    shot = tmp_path / "report.png"
    subprocess.run(
        [exe, *flags, "--window-size=1100,3000", f"--screenshot={shot}", (written / "report.html").as_uri()],
        capture_output=True,
        timeout=120,
    )
    with Image.open(shot) as im:
        assert im.size == (1100, 3000)
        assert len(im.convert("RGB").getcolors(maxcolors=1_000_000) or []) > 100


def test_report_cli(capsys, tmp_path):
    assert main(["report", "--scenario", "nope", "--out", str(tmp_path / "r")]) == 2
    assert "shipped scenarios" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def _sections(md: str) -> dict[str, str]:
    """The Markdown report's level-2 sections by heading."""
    return {part.split("\n", 1)[0]: part for part in re.split(r"^## ", md, flags=re.M)[1:]}


def test_derivation_states_the_pivot_friction_its_equations_contain(written):
    """Issue 26: the assumptions said "no other friction" above equations with the pivot friction c."""
    md = (written / "report.md").read_text(encoding="utf-8")
    derivation = _sections(md)["Derivation"]
    assert "no other friction" not in md
    assert "friction c at the pivot" in derivation
    assert re.search(r"\$\$\n[^$]*\bc\b[^$]*\n\$\$", derivation)  # an equation that holds c
    parameters = _sections(md)["Parameters and conventions"]
    assert "| c | pivot friction [N m s/rad] | 0 | 0 |" in parameters


def test_open_loop_under_linear_models_and_both_impulse_responses_tabled(written):
    """Issue 26: the open-loop figure sat under "PID on the angle"; the "T1 and T2 impulse
    responses" table had only T1's phi row (T2's x does not settle: its final value is "-")."""
    md = (written / "report.md").read_text(encoding="utf-8")
    sections = _sections(md)
    assert "Open-loop step response" in sections["Linear models"]
    assert "Open-loop" not in sections["PID on the angle"]
    pid = sections["PID on the angle"]
    table = pid[pid.index("*T1 and T2 impulse responses*") :]
    rows = [line for line in table.splitlines() if line.startswith("| ")][1:]
    assert [row.split(" | ")[0] for row in rows] == ["| phi (T1 impulse response)", "| x (T2 impulse response)"]
    assert rows[1].endswith("| - |")  # T2 is marginally stable: no final value
    header = next(line for line in table.splitlines() if line.startswith("| signal"))
    assert " | \\|peak\\| | " in header  # the magnitude, escaped for Markdown
