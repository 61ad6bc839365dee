"""Ctrl-C on every long command: a real SIGINT to the process group of a subprocess (as a terminal
sends it, so ffmpeg gets it too), while the command is in its long part.

Deterministic by construction, not by timing: a hook on the command's work function (its n-th call,
or after it returned) touches a marker and then holds the command there until the test's Ctrl-C has
arrived, so no command can finish first and none is interrupted before its work began.  Each command
ends with one line, "invpend: interrupted", exit status 130 and nothing written; a sweep keeps the
chunks that finished and still exits 130.  The commands run in parallel (they are mostly waiting for
their imports), so the whole test takes about as long as the slowest.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from .conftest import unavailable

#: runs invpend's main() in the subprocess with one function wrapped: at its n-th call ("before" the
#: call, or "after" it returned) a marker file appears and the command waits there until the test has
#: sent Ctrl-C and said so (the file INVPEND_TEST_SENT): a KeyboardInterrupt ends the wait, or, where the
#: command turns SIGINT into a flag it checks between pieces of work (a sweep), the wait returns to it
LAUNCHER = """
import importlib, os, pathlib, sys, time
marker = pathlib.Path(os.environ["INVPEND_TEST_MARKER"])
sent = pathlib.Path(os.environ["INVPEND_TEST_SENT"])
module, attr, when, nth = os.environ["INVPEND_TEST_HOOK"].split(":")
owner = importlib.import_module(module)
*path, name = attr.split(".")
for part in path:
    owner = getattr(owner, part)
original = getattr(owner, name)
calls = [0]
def hold():
    marker.touch()
    deadline = time.monotonic() + 300
    while not sent.exists():
        if time.monotonic() > deadline:
            sys.exit("test hook: no Ctrl-C came")
        time.sleep(0.005)
def hooked(*args, **kwargs):
    calls[0] += 1
    if when == "before" and calls[0] == int(nth):
        hold()
    out = original(*args, **kwargs)
    if when == "after" and calls[0] == int(nth):
        hold()
    return out
setattr(owner, name, hooked)
from invpend.cli import main
sys.exit(main(sys.argv[1:]))
"""

SPEC_PLAN = (
    'kind = "gains"\n[scenario]\ncontroller = { type = "lqr" }\n[gains]\nq_theta = [1, 100, 500]\nr = [0.1, 2, 500]\n'
)
SPEC_RUN = (
    'kind = "roa"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 10.0 }\n'
    '[roa]\ntheta = [-1, 1, 500]\ntheta_dot = [-3, 3, 100]\ncontrollers = ["lqr"]\n'
)
LONG_SCENARIO = (
    'controller = { type = "lqr" }\ninitial = { theta = 0.2 }\nsimulation = { duration = 200.0, output_dt = 0.01 }\n'
    "analysis = { max_caught_angle = true }\n"
)

DRAW = "invpend.plotting.animation:_Scene.draw"

# name: (argv after "invpend" with OUT for the output, the hook: module:function:before|after:n-th call)
COMMANDS = {
    "simulate": (["simulate", "{dir}/long.toml", "--out", "OUT"], "invpend.app.runner:simulate:before:1"),
    # the third frame: two are drawn (and, for the MP4, piped to ffmpeg) when Ctrl-C comes
    "animate-gif": (["animate", "swing-up", "--out", "OUT.gif", "--quiet"], f"{DRAW}:before:3"),
    "animate-mp4": (["animate", "swing-up", "--out", "OUT.mp4", "--quiet"], f"{DRAW}:before:3"),
    "report": (["report", "--out", "OUT", "--quiet"], "invpend.documents.problem4:reproduce:before:1"),
    "derive": (["derive", "--pendulum", "uniform-rod", "--out", "OUT.md"], "invpend.models.symbolic:derive:before:1"),
    "sweep-planning": (["sweep", "{dir}/plan.toml", "--out", "OUT"], "invpend.app.sweeps:plan:before:1"),
    # after the second chunk returned: two chunks are kept, whatever the machine's speed
    "sweep-running": (["sweep", "{dir}/run.toml", "--out", "OUT", "--json"], "invpend.app.sweeps:run_chunk:after:2"),
}  # fmt: skip


def _start(name, tmp_path):
    args, hook = COMMANDS[name]
    work = tmp_path / name
    work.mkdir()
    (work / "long.toml").write_text(LONG_SCENARIO)
    (work / "plan.toml").write_text(SPEC_PLAN)
    (work / "run.toml").write_text(SPEC_RUN)
    argv = [a.replace("{dir}", str(work)).replace("OUT", str(work / "out")) for a in args]
    env = os.environ | {
        "INVPEND_TEST_MARKER": str(work / "marker"),
        "INVPEND_TEST_SENT": str(tmp_path / f"{name}.sent"),
        "INVPEND_TEST_HOOK": hook,
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", LAUNCHER, *argv],
        cwd=work,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, like a terminal's foreground job
    )
    return proc, work


def _interrupt_all(started: dict, timeout: float = 240.0) -> None:
    """Ctrl-C to each command as soon as its marker says it is held inside its long part, then tell
    its hook that the signal was sent (all watched at once; the timeout only stops a hung test)."""
    pending = set(started)
    start = time.monotonic()
    while pending:
        assert time.monotonic() - start < timeout, f"never reached their long part: {sorted(pending)}"
        for name in sorted(pending):
            proc, work = started[name]
            assert proc.poll() is None, (name, "ended before Ctrl-C", proc.communicate())
            if (work / "marker").exists():
                os.killpg(proc.pid, signal.SIGINT)
                (work.parent / f"{name}.sent").touch()
                pending.discard(name)
        time.sleep(0.02)


def test_ctrl_c_on_every_long_command(tmp_path):
    from invpend.plotting.animation import ffmpeg_path

    names = [n for n in COMMANDS if n != "animate-mp4" or ffmpeg_path() is not None]  # the test extra has ffmpeg
    started = {name: _start(name, tmp_path) for name in names}
    try:
        _interrupt_all(started)
        results = {name: (*proc.communicate(timeout=240), proc.returncode) for name, (proc, _) in started.items()}
    finally:
        for proc, _ in started.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    problems = [f"{name}: {why}" for name, r in results.items() if (why := _check(name, *r, started[name][1]))]
    assert not problems, "\n".join(problems)
    if "animate-mp4" not in names:
        unavailable("no ffmpeg (pip install imageio-ffmpeg): Ctrl-C on the MP4 animation was not tried")


def _check(name: str, out: str, err: str, code: int, work: Path) -> str:
    """What is wrong with one interrupted command's ending ("" if nothing)."""
    if name == "sweep-running":
        lines = err.splitlines()
        if code != 130 or len(lines) != 1 or "kept the " not in lines[0]:
            return f"exit {code}, stderr {err[-300:]!r}"
        kept = int(lines[0].split("kept the ")[1].split(" of ")[0])
        if lines[0] != f"invpend: interrupted: kept the {kept} of 50000 runs that finished" or not 0 < kept < 50000:
            return f"stderr {err!r}"
        summary = json.loads(out)
        written = (work / "out" / "results.csv").read_text().splitlines()
        if not (summary["interrupted"] and summary["finished"] == kept and len(written) == kept + 1):
            return f"kept {kept} runs but wrote {len(written) - 1}: {summary}"
        return ""
    if (code, err, out) != (130, "invpend: interrupted\n", ""):
        return f"exit {code}, stdout {out[-200:]!r}, stderr {err[-300:]!r}"
    left = sorted(p.name for p in work.iterdir())  # nothing written: no output, no temporary file beside it
    return "" if left == ["long.toml", "marker", "plan.toml", "run.toml"] else f"left {left}"
