"""The ``invpend`` argument parser (the CLI reference is generated from :func:`parser`)."""

from __future__ import annotations

import argparse

from .. import __version__
from .tune import add_parser as add_tune


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2
        self.exit(2, f"invpend: error: {message}\n")


def _model_options(p: argparse.ArgumentParser, *, json_flag: bool = True) -> None:
    g = p.add_argument_group("model options")
    g.add_argument("--preset", default=None, help="problem4 (default) or problem4-pid (I = 0.014)")
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter: M m b l I g c, or motor R Kt Ke N r (repeatable), e.g. --set b=0",
    )
    g.add_argument(
        "--preset-file",
        default=None,
        metavar="FILE",
        help="parameters (and a [motor]) from a preset TOML, e.g. the one invpend identify writes",
    )
    g.add_argument("--pendulum", default="inertia", choices=["inertia", "point-mass", "uniform-rod"])
    g.add_argument("--convention", default="problem4", choices=["problem4", "seed000"])
    g.add_argument(
        "--input", default="force", choices=["force", "acceleration", "voltage"], help="voltage: the motor's, [V]"
    )
    g.add_argument(
        "--matrices",
        default=None,
        metavar="problem4|FILE",
        help="use Problem 4's printed A, B, C, D, or read them from a TOML/JSON file",
    )
    if json_flag:
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def parser() -> argparse.ArgumentParser:
    """The ``invpend`` argument parser, every subcommand with its options (the CLI reference is made from it).

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    top = _Parser(prog="invpend", description="Model and control the cart-pole inverted pendulum.")
    top.add_argument("--version", action="version", version=f"invpend {__version__}")
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _model_commands(sub)
    _scenario_commands(sub)
    _study_commands(sub)
    _more_commands(sub)
    return top


def _model_commands(sub) -> None:
    """Add the linear-model commands: model, lqr, pid, derive."""
    p = sub.add_parser("model", help="linear model, poles, controllability, transfer functions")
    _model_options(p)

    p = sub.add_parser("lqr", help="LQR design: K, S, closed-loop poles")
    _model_options(p)
    w = p.add_mutually_exclusive_group()
    w.add_argument("--q-diag", default=None, metavar="a,b,c,d", help="diagonal of Q")
    w.add_argument("--q", default=None, metavar="FILE", help="Q from a TOML/JSON file (key Q)")
    p.add_argument("--r", type=float, default=1.0, metavar="R", help="input weight R > 0 (default 1)")

    p = sub.add_parser("pid", help="seed 001's angle PID: T1, T2, poles, stability")
    _model_options(p)
    p.add_argument("--kp", type=float, default=None, help="proportional gain (default: seed 001's angle PID)")
    p.add_argument("--ki", type=float, default=None, help="integral gain (default: seed 001's)")
    p.add_argument("--kd", type=float, default=None, help="derivative gain (default: seed 001's)")
    p.add_argument("--tau", type=float, default=None, help="derivative filter time constant [s] (default: ideal)")

    p = sub.add_parser("derive", help="symbolic derivation (Newton-Euler and Lagrange) as a document")
    _model_options(p, json_flag=False)
    p.add_argument("--format", default="markdown", choices=["markdown", "latex", "text"])
    p.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of stdout")


def _scenario_commands(sub) -> None:
    """Add the scenario commands: simulate, diagram, animate."""
    p = sub.add_parser("simulate", help="closed-loop simulation of a scenario on the nonlinear plant")
    p.add_argument("scenario", nargs="?", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of a scenario file")
    p.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default ./out/SCENARIO, the scenario's name)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")

    p = sub.add_parser("diagram", help="block diagram of a scenario's closed loop (PNG or SVG)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--out", required=True, metavar="FILE", help="FILE.png or FILE.svg")

    p = sub.add_parser("animate", help="animate a scenario's run (GIF, or MP4 with ffmpeg)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--out", required=True, metavar="FILE", help="FILE.gif or FILE.mp4")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of video (default 25)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1)")
    p.add_argument("--duration", type=float, default=None, help="animate only the first DURATION seconds")
    p.add_argument("--no-plots", action="store_true", help="the cart-pole only, without the theta(t), x(t) plots")
    p.add_argument("--dpi", type=int, default=80)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _study_commands(sub) -> None:
    """Add the studies: report, sweep, mpc-study."""
    p = sub.add_parser("report", help="one self-contained HTML report of the whole study, and a Markdown twin")
    p.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="FILE",
        help="a scenario to include (repeatable; default: lqr, pid-impulse, double-pid-step, lqr-saturated, swing-up, "
        "and mpc-constrained with the mpc extra)",
    )
    p.add_argument("--out", default="out/report", metavar="DIR", help="output folder (default ./out/report)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("sweep", help="many runs: region of attraction, robustness, gain grids")
    p.add_argument("spec", nargs="?", help="a sweep TOML file, or the name of a shipped one (roa, robustness, gains)")
    p.add_argument("--list", action="store_true", help="list the shipped sweep specs")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of a sweep file")
    p.add_argument("--out", default="out/sweep", metavar="DIR", help="output folder (default ./out/sweep)")
    p.add_argument("--workers", type=int, default=None, help="run on a local Dask cluster of N worker processes")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument(
        "--format",
        default=None,
        choices=["csv", "parquet"],
        help="results.csv, or above 200000 runs (or with --resume) a dataset results/ of one file per chunk, "
        "written as chunks finish (Parquet by default where invpend[parquet] is installed, else CSV)",
    )
    p.add_argument("--chunk", type=int, default=None, metavar="N", help="runs per chunk (task, dataset file)")
    p.add_argument(
        "--resume", action="store_true", help="finish a killed sweep's dataset in --out: run only the missing chunks"
    )

    p = sub.add_parser(
        "mpc-study", help="constrained and optimal control compared: swing-ups, region of attraction, solve times"
    )
    p.add_argument("--out", default="out/mpc-study", metavar="DIR", help="output folder (default ./out/mpc-study)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _more_commands(sub) -> None:
    """Add export-gains, studio, identify, reproduce and tune."""
    p = sub.add_parser("export-gains", help="a scenario's controller gains for firmware (C header or JSON)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--format", default="json", choices=["c", "json"])
    p.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of stdout")

    p = sub.add_parser("studio", help="design and tune the controller live in a browser (needs invpend[studio])")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=5006, help="port (default 5006)")
    p.add_argument(
        "--scenario", default=None, metavar="FILE|NAME", help="start from a scenario or tune file, or a shipped name"
    )
    p.add_argument("--no-show", action="store_true", help="do not open a browser")

    p = sub.add_parser("identify", help="fit M, m, b, l, I, c (and motor constants) to measured experiments")
    p.add_argument("experiments", nargs="+", metavar="EXPERIMENT", help="CSV or Parquet files, one experiment each")
    p.add_argument("--fit", required=True, metavar="NAMES", help="parameters to fit, comma-separated, e.g. M,b,l,I")
    p.add_argument(
        "--fix", action="append", default=[], metavar="KEY=VALUE", help="a known (measured) value, repeatable"
    )
    p.add_argument(
        "--initial",
        default="fit",
        choices=["fit", "data"],
        help="each experiment's initial state: fitted (default) or taken from the first samples",
    )
    p.add_argument(
        "--holdout", type=float, default=0.25, help="last fraction of each experiment kept for validation (0.25)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="write summary, figures and the preset TOML here")
    _model_options(p)

    p = sub.add_parser("reproduce", help="Problem 4 end to end: summary, summary.json and figures")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    add_tune(sub)
