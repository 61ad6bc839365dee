"""The README is a landing page whose every example runs and whose every number is recomputed here.

Issue 26: at most 300 lines; the two Quick start commands; one install section with both forms;
examples for the API, the CLI, the environments and the studio that run as written; each number
it quotes computed by a test (here) or, for the speed figures, which are measurements and not
computations, found in benchmarks/README.md's table of figures to quote.  A stale number fails
with the value to write.  The same holds for the numbers of the docs pages this module names.
"""

from __future__ import annotations

import doctest
import re
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

from invpend import cli
from invpend.design.lqr import lqr
from invpend.models.linear import problem4_model

from .conftest import require

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BENCHMARKS = (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")


def _section(text: str, title: str) -> str:
    """The text under the heading ``title`` (any level), up to the next heading of that level or above."""
    m = re.search(rf"^(#+) {re.escape(title)}\n", text, flags=re.M)
    assert m, f"no section {title!r}"
    rest = text[m.end() :]
    end = re.search(rf"^#{{1,{len(m.group(1))}}} ", rest, flags=re.M)
    return rest[: end.start()] if end else rest


def _blocks(text: str, lang: str = "") -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.M | re.S)


def _quoted(text: str, pattern: str) -> str:
    m = re.search(pattern, text)
    assert m, f"the README no longer says {pattern!r}"
    return m.group(1)


def _check(what: str, quoted: str, computed: float, fmt: str) -> None:
    now = format(computed, fmt)  # compared as numbers of the printed digits: 4.8e-5 is 4.8e-05
    assert float(quoted) == float(now), f"README: {what} is {now} now, it says {quoted}"


# ---------------------------------------------------------------- the page itself
def test_the_readme_is_a_landing_page_of_at_most_300_lines():
    assert len(README.splitlines()) <= 300
    quick = _blocks(_section(README, "Quick start"))[0]
    assert [ln.split("#")[0].strip() for ln in quick.splitlines() if ln.strip()] == ["make run", "make test"]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^run: ", makefile, flags=re.M) and re.search(r"^test: ", makefile, flags=re.M)
    assert README.count("## Install and extras") == 1
    assert "scenario reference: generated" not in README  # the generated reference lives on the docs site


def test_every_relative_link_of_the_readme_exists():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    assert links
    missing = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert not missing, missing


def test_the_install_section_names_the_extras_pyproject_declares_in_both_forms():
    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    section = _section(README, "Install and extras")
    listed = re.findall(r"^\| `([a-z]+)` \|", section, flags=re.M)
    assert sorted(listed) == sorted(extras)
    checkout = re.findall(r"pip install -e '\.\[([a-z,]+)\]'", section)
    index = re.findall(r"pip install 'invpend\[([a-z,]+)\]'", section)
    assert checkout and set(checkout) == set(index)
    for group in checkout:
        assert set(group.split(",")) <= extras, group


# ---------------------------------------------------------------- the examples run
def _doctest_blocks():
    return [b for b in _blocks(README, "python") if b.lstrip().startswith(">>>")]


def test_the_python_examples_run_and_print_what_the_readme_shows():
    """The API and the environments blocks, as doctests sharing one namespace (the second uses
    the first's imports); their outputs (K, the swing-up's peak force, 500 steps) are computed."""
    blocks = _doctest_blocks()
    assert len(blocks) == 2
    if "gymnasium" in blocks[1]:
        require("gymnasium")
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    parser = doctest.DocTestParser()
    globs: dict = {}
    for i, block in enumerate(blocks):
        test = parser.get_doctest(block, globs, f"README python block {i + 1}", "README.md", 0)
        runner.run(test, clear_globs=False)
        globs = test.globs
    assert runner.summarize(verbose=False).failed == 0


def _cli_lines() -> list[str]:
    """Every ``invpend ...`` command of the README: in its shell blocks and in its tables."""
    lines = []
    for block in _blocks(README):
        lines += [ln.split("  #")[0].strip() for ln in block.splitlines() if ln.startswith("invpend ")]
    lines += re.findall(r"`(invpend [^`]+)`", README)
    return lines


def test_every_command_line_of_the_readme_parses():
    lines = _cli_lines()
    assert len(lines) >= 20
    for line in lines:
        try:
            cli.parser().parse_args(shlex.split(line)[1:])
        except SystemExit:
            pytest.fail(f"README: {line!r} does not parse")


def test_the_scenario_file_example_is_a_valid_scenario(tmp_path):
    from invpend.app import scenarios

    block = _blocks(_section(README, "The command line"), "toml")[0]
    (tmp_path / "my-rig.toml").write_text(block)
    sc = scenarios.load(tmp_path / "my-rig.toml")
    assert sc.spec.controller.type == "lqr"


def test_the_shipped_names_the_readme_uses_exist():
    from invpend.app import scenarios, sweeps

    names = set(scenarios.shipped())
    for line in _cli_lines():
        words = shlex.split(line)
        if words[1] in ("simulate", "animate", "diagram", "export-gains") and len(words) > 2:
            if not words[2].startswith("-") and not words[2].endswith(".toml"):
                assert words[2] in names, line
        if words[1] == "sweep" and len(words) > 2 and not words[2].startswith("-"):
            assert words[2] in sweeps.shipped(), line
        if words[1] == "tune" and len(words) > 2 and not words[2].startswith("-"):
            assert (ROOT / "src" / "invpend" / "data" / "tune" / f"{words[2]}.toml").exists(), line
        if words[1] == "studio" and "--scenario" in words:  # a scenario or a tune sheet
            name = words[words.index("--scenario") + 1]
            assert name in names or (ROOT / "src" / "invpend" / "data" / "tune" / f"{name}.toml").exists(), line


def test_the_studio_address_names_page_inputs():
    import dataclasses
    from urllib.parse import parse_qs

    from invpend.studio import core

    query = _quoted(_section(README, "The studio"), r"`/\?([^`]+)`")
    fields = {f.name for f in dataclasses.fields(core.Settings)}
    assert set(parse_qs(query)) <= fields, query


# ---------------------------------------------------------------- every number it quotes
def test_the_lqr_gain_quoted_is_the_one_on_the_printed_matrices():
    K = lqr(problem4_model(), Q=np.eye(4), R=1.0).K.ravel()
    text = ", ".join(f"{k:.4f}" for k in K)
    for quoted in re.findall(r"K = \[([-0-9., ]+)\]", README):
        assert quoted == text, f"README: K = [{text}], it says [{quoted}]"


def test_the_swing_up_figures_are_the_shipped_runs():
    """The README's intro and the design guide's swing-up paragraph, each to the digits it prints."""
    from invpend.app import runner, scenarios

    sc = scenarios.load("swing-up")
    s = runner.run(sc).summary()["swing_up"]
    assert s["upright_band_rad"] == 0.05
    design = (ROOT / "docs" / "guide" / "design.md").read_text(encoding="utf-8")
    for where, text in (("README", _section(README, "invpend")), ("design.md", _section(design, "Swing-up"))):
        line = " ".join(text.split())
        for what, pattern, value in (
            ("the hand-over time", r"hand-over (?:to LQR )?at ([0-9.]+) s", s["handover"]["time"]),
            ("the time to upright", r"0\.05 rad from ([0-9.]+) s", s["swing_up_time"]),
            ("the peak force", r"peak force ([0-9.]+) N", s["peak_force"]),
            ("the peak cart excursion", r"peak cart excursion ([0-9.]+) m", s["peak_cart_excursion"]),
        ):
            quoted = _quoted(line, pattern)
            digits = len(quoted.split(".")[1]) if "." in quoted else 0
            _check(f"{where}: {what}", quoted, value, f".{digits}f")
    line = " ".join(_section(README, "invpend").split())
    _check("the motor", _quoted(line, r"with a ([0-9.]+) N motor"), s["force_limit"], "g")
    _check("the track", _quoted(line, r"on a ±([0-9.]+) m track"), s["track_limit"], "g")


def test_the_pid_cart_drift_is_the_final_value_theorems():
    from invpend.design.pid import PID
    from invpend.params import preset

    p = preset("problem4-pid")  # the parameters seed 001's PID code uses
    x = -p.g / (PID().ki - p.b * p.g)  # x(inf) after a unit impulse: lim s->0 of s * X(s)
    _check("the PID's cart drift", _quoted(README, r"creeps to\s+([−\-0-9.]+) m").replace("−", "-"), x, ".0f")
    design = (ROOT / "docs" / "guide" / "design.md").read_text(encoding="utf-8")
    quoted = _quoted(design, r"the cart creeps to x = −g/\(Ki − b g\) = ([−\-0-9.]+) m").replace("−", "-")
    _check("design.md: the PID's cart drift", quoted, x, ".0f")


def test_the_largest_stable_sample_time_is_computed():
    from invpend.design import digital
    from invpend.models.linear import linearize
    from invpend.params import preset

    sys = linearize(preset("problem4"))
    K = lqr(sys).K
    ts = digital.max_sample_time(sys, K)
    _check("the largest stable Ts", _quoted(README, r"up to Ts = ([0-9.]+) ms"), 1e3 * ts, ".1f")
    design = " ".join((ROOT / "docs" / "guide" / "design.md").read_text(encoding="utf-8").split())
    _check("design.md: the largest Ts", _quoted(design, r"([0-9.]+) ms for Problem 4's LQR"), 1e3 * ts, ".1f")
    delayed = 1e3 * digital.max_sample_time(sys, K, delay=True)
    _check("design.md: with a delay", _quoted(design, r"([0-9.]+) ms with one sample of delay"), delayed, ".1f")


def test_the_command_comments_are_what_the_commands_compute():
    from invpend.app import runner, scenarios, sweeps

    block = " ".join(_blocks(_section(README, "The command line"))[0].split())
    sc = scenarios.load("open-loop")
    run = runner.run(sc)
    _check("the open loop's fall", _quoted(block, r"falls at ([0-9.]+) s"), run.trajectory.event_time, ".3f")
    assert run.trajectory.event == "fell"
    _check("its initial angle", _quoted(block, r"s from ([0-9.]+) rad"), sc.z0[0], "g")
    sat = runner.run(scenarios.load("lqr-saturated"))
    _check("the saturated LQR's catch", _quoted(block, r"catches up to ([0-9.]+) rad"), sat.max_caught_angle, ".3f")
    _check("the saturated motor", _quoted(block, r"a ([0-9.]+) N motor"), sat.trajectory.loop.u_max, "g")
    spec = tomllib.loads(sweeps.shipped()["robustness"].read_text())
    _check("the robustness sweep's plants", _quoted(block, r"on ([0-9]+) plants"), spec["robustness"]["samples"], "d")


def test_the_first_run_compile_figure_is_the_one_the_message_says():
    from invpend.sim import compiling

    pages = [_section(README, "Quick start")] + [
        (ROOT / "docs" / page).read_text(encoding="utf-8") for page in ("getting-started.md", "guide/simulation.md")
    ]
    for text in pages:
        quoted = _quoted(" ".join(text.split()), r"about ([0-9]+) s on 2 cores")
        assert int(quoted) == compiling.SECONDS[compiling.ENGINE]
    assert f"about {compiling.SECONDS[compiling.ENGINE]} s" in compiling.message(compiling.ENGINE)


def test_the_speed_figures_are_benchmarks_readme_quiet_table():
    """Measurements, not computations: every figure of the README's table (and the machine it names)
    is in benchmarks/README.md's table of the figures to quote."""
    table = _section(BENCHMARKS, "Quiet re-measurement (the figures to quote)")
    section = " ".join(_section(README, "Measured speed").split(" "))
    assert "AMD EPYC" in " ".join(section.split()) and "AMD EPYC" in table
    rows = [r for r in section.splitlines() if r.startswith("| ") and not r.startswith("| what") and "---" not in r]
    assert len(rows) >= 6
    for row in rows:
        what, *figures = [c.strip() for c in row.strip("|").split("|")]
        numbers = re.findall(r"[0-9][0-9,]*(?:\.[0-9]+)?", " ".join(figures))
        assert numbers, row
        for n in numbers:  # each as a whole number of the table (0.409, not the 409 of 0.4091)
            assert re.search(rf"(?<![0-9.,]){re.escape(n)}(?![0-9]|[.,][0-9])", table), (
                f"README's speed figure {n} ({what}) is not in benchmarks/README.md's quiet table: quote that table"
            )


def test_the_errata_counts_are_the_documents():
    from invpend.documents import report

    block = re.search(r"<!-- errata-counts -->(.*?)<!-- /errata-counts -->", README, flags=re.S)
    assert block and " ".join(block.group(1).split()) == report.errata_summary()


# ---------------------------------------------------------------- the docs pages' numbers
def test_the_identification_guide_quotes_the_rank_the_check_finds(capsys):
    """docs/guide/identification.md's identifiability example: the rank and the number of unknowns
    are what `invpend identify` finds for the shipped chirp experiment."""
    page = (ROOT / "docs" / "guide" / "identification.md").read_text(encoding="utf-8")
    m = re.search(r"\$ (invpend identify \S+ --fit \S+)\n", page)
    assert m, "the guide lost its identifiability example"
    argv = shlex.split(m.group(1).replace("chirp.csv", str(ROOT / "src/invpend/data/experiments/chirp.csv")))
    assert cli.main(argv[1:]) == 2
    err = capsys.readouterr().err
    rank, unknowns = re.search(r"rank (\d+) for (\d+) unknowns", err).groups()
    quoted = re.search(r"rank (\d+) for (\d+) unknowns", page).groups()
    assert quoted == (rank, unknowns), f"identification.md: rank {rank} for {unknowns} unknowns, it says {quoted}"


def test_the_models_guide_and_getting_started_quote_computed_numbers():
    from invpend.models.linear import linearize
    from invpend.params import preset

    models = " ".join((ROOT / "docs" / "guide" / "models.md").read_text(encoding="utf-8").split())
    printed = problem4_model()
    b0 = linearize(preset("problem4").replace(b=0.0))
    diff = max(np.abs(printed.A - b0.A).max(), np.abs(printed.B - b0.B).max())
    _check("models.md: the largest difference", _quoted(models, r"largest difference ([0-9.e-]+)\)"), diff, ".1e")
    digits = _quoted(models, r"printed digits \(([^;]+);").replace("−", "-").split(", ")
    A, B = b0.A, b0.B.ravel()
    assert [float(d) for d in digits] == [round(A[1, 0], 2), round(A[3, 0], 4), round(B[1], 4), round(B[3], 4)]
    start = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    K = lqr(printed).K.ravel()
    assert re.search(r"K = \[([^\]]+)\]", start).group(1).replace("−", "-") == ", ".join(f"{k:.4f}" for k in K)
