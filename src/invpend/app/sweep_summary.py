"""A sweep's answers, read back chunk by chunk in bounded memory: the summary (and its text), the
per-run table, exact streaming percentiles, and the bounded grids and histograms the figures draw."""

from __future__ import annotations

import math

import numpy as np

from ..analysis.margins import gain_margin_text
from ..models import linear
from ..params import PARAMETER_NAMES
from .sweep_caught import CAUGHT_MEANS, _time_constant, slowest_motion_rate
from .sweep_plan import Job, limit_label
from .sweep_store import COLUMNS, SweepResult


def table(result: SweepResult) -> list[dict]:
    """One row per finished run: its labels and results (for small sweeps).

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    list of dict
        Column name to value, per run.
    """
    out = []
    for _, cols in result.chunks():
        keys = list(cols)
        for i in range(len(cols["caught"])):
            row = {}
            for k in keys:
                v = cols[k][i]
                if k == "caught":
                    v = bool(v)
                elif k == "steps":
                    v = int(v)
                elif k in ("controller", "event"):
                    v = str(v)
                else:
                    v = _num(v) if k in COLUMNS else float(v)  # a label as it is (max_force = inf)
                row["settling_time" if k == "settling" else k] = v
            out.append(row)
    return out


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def percentiles(values, q) -> list[float] | None:
    """``np.percentile`` (linear) of every value ``values()`` yields, in bounded memory.

    ``values`` is a factory of chunk iterators (the column is read back chunk-wise, never whole):
    each order statistic is bracketed by histogram passes (1024 bins a pass) until its bracket
    holds at most 2^16 values, which are then sorted: the result is exact, as np.percentile's.
    """
    n, lo, hi = 0, math.inf, -math.inf
    for v in values():
        if v.size:
            n, lo, hi = n + v.size, min(lo, float(v.min())), max(hi, float(v.max()))
    if n == 0:
        return None
    out = []
    for p in q:
        h = (n - 1) * p / 100.0
        k = int(math.floor(h))
        a = _kth(values, k, lo, hi)
        b = _kth(values, min(k + 1, n - 1), lo, hi) if h > k else a
        t = h - k
        out.append(float(b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t))  # numpy's _lerp
    return out


#: a bracket with at most this many values is sorted (bounds the memory of percentiles())
EXACT = 1 << 16


def _kth(values, k: int, lo: float, hi: float) -> float:
    """The k-th smallest value (0-based): bracket [lo, hi] (or [lo, hi)) narrowed by histograms."""
    below, closed = 0, True  # values < lo already counted
    while True:

        def inside(v, lo=lo, hi=hi, closed=closed):
            return v[(v >= lo) & ((v < hi) | (closed & (v == hi)))]

        count, vmin, vmax = 0, math.inf, -math.inf
        for v in values():
            w = inside(v)
            if w.size:
                count, vmin, vmax = count + w.size, min(vmin, float(w.min())), max(vmax, float(w.max()))
        if vmin == vmax:
            return vmin
        lo, hi, closed = vmin, vmax, True
        edges = np.linspace(lo, hi, 1025)
        if count <= EXACT or not np.all(np.diff(edges) > 0):
            if count > EXACT:  # a range of a few floats: count the distinct values
                uniq: dict = {}
                for v in values():
                    u, c = np.unique(inside(v), return_counts=True)
                    for x, n in zip(u.tolist(), c.tolist()):
                        uniq[x] = uniq.get(x, 0) + n
                keys = sorted(uniq)
                cum = np.cumsum([uniq[x] for x in keys])
                return float(keys[int(np.searchsorted(cum, k - below, side="right"))])
            got = np.sort(np.concatenate([inside(v) for v in values()]))
            return float(got[k - below])
        counts = np.zeros(1024, dtype=np.int64)
        for v in values():
            counts += np.histogram(inside(v), bins=edges)[0]
        cum = np.cumsum(counts)
        i = int(np.searchsorted(cum, k - below, side="right"))
        below += int(cum[i - 1]) if i else 0
        lo, hi, closed = float(edges[i]), float(edges[i + 1]), i == 1023


def summarize(result: SweepResult) -> dict:
    """The sweep's answers (what the figures show too), read back chunk by chunk.

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    dict
        Per kind: caught fractions, largest caught angles [rad], settling-time percentiles [s],
        sensitivities; strict-JSON ready.
    """
    job, n = result.job, result.finished
    out: dict = {"name": job.spec_name, "kind": job.kind, "runs": job.runs, "finished": n,
                 "interrupted": result.interrupted}  # fmt: skip
    if job.input != "force":  # peak_force and the limits are then the input's (volts for the motor)
        out["input_unit"] = job.input_unit
    if job.kind == "roa":
        th, thd = job.extra["theta"], job.extra["theta_dot"]
        j0 = int(np.argmin(np.abs(thd)))  # the theta_dot0 closest to 0
        per = th.size * thd.size
        stats = {}
        for a, cols in result.chunks(("caught", "theta0", "theta_dot0")):
            blk = a // per
            s = stats.setdefault(blk, {"n": 0, "caught": 0, "largest": 0.0, "any": False})
            c = cols["caught"].astype(bool)
            s["n"] += c.size
            s["caught"] += int(c.sum())
            at0 = c & (cols["theta_dot0"] == thd[j0])
            if at0.any():
                s["largest"] = max(s["largest"], float(np.abs(cols["theta0"][at0]).max()))
                s["any"] = True
        best = {}
        for blk, (_, _, _, fmax, fixed) in enumerate(job.blocks):
            s = stats.get(blk)
            if s is None or s["n"] < per:
                continue
            key = f"{fixed['controller']}, {limit_label(job, fmax)}"
            best[key] = {
                "largest_caught_abs_theta0_at_theta_dot_0": s["largest"],
                "theta_dot0_used": float(thd[j0]),
                "at_the_grid_edge": bool(s["any"] and s["largest"] >= float(np.max(np.abs(th))) - 1e-12),
                "caught_fraction_of_grid": s["caught"] / per,
            }
        out["region_of_attraction"] = best
        out["caught_means"] = CAUGHT_MEANS
        out["slowest_motion_mode_time_constant_s"] = {
            fixed["controller"]: _time_constant(
                slowest_motion_rate(ctrl, job.extra["params"], input=job.input, motor=job.motor)
            )
            for _, _, ctrl, _, fixed in job.blocks
        }
    elif job.kind == "robustness":
        caught = sum(int(c["caught"].sum()) for _, c in result.chunks(("caught",)))
        out["stable_fraction"] = caught / n if n else None
        # a caught run can still be outside the settling bands at its end: percentiles over those that settled
        settled = sum(int((c["caught"].astype(bool) & np.isfinite(c["settling_time"].astype(float))).sum())
                      for _, c in result.chunks(("caught", "settling_time")))  # fmt: skip
        out["settled_fraction_of_caught"] = settled / caught if caught else None
        ok = (("caught",), lambda c: c["caught"].astype(bool))
        for key, col in (("settling_time_percentiles", "settling_time"), ("peak_force_percentiles", "peak_force")):
            p = percentiles(result.column(col, ok), [5, 50, 95])
            out[key] = dict(zip(("p5", "p50", "p95"), p)) if p else None
        out["sensitivity"] = _sensitivity(result)
        out["linear_view"] = _linear_view(job, n)
    else:
        axes = job.extra["axes"]
        names = list(axes)
        best, caught = None, 0
        for _, cols in result.chunks():
            ok = cols["caught"].astype(bool)
            caught += int(ok.sum())
            settle = cols["settling_time"].astype(float)
            score = np.where(ok & np.isfinite(settle), settle, np.inf)
            if np.isfinite(score).any():
                i = int(np.argmin(score))
                if best is None or score[i] < best[0]:
                    best = (float(score[i]), {k: float(cols[k][i]) for k in names}, float(cols["peak_force"][i]),
                            {k: float(cols[k][i]) for k in cols if k not in COLUMNS})  # fmt: skip
        if best is not None:
            score, point, force, labels = best
            edge = any(point[k] in (float(v[0]), float(v[-1])) for k, v in axes.items())
            out["best"] = labels | {"settling_time": score, "peak_force": force, "at_the_grid_edge": bool(edge)}
        out["stable_fraction"] = caught / n if n else None
        out["axes"] = {k: v.tolist() for k, v in axes.items()}
        out["grid"] = names
    return out


def format_summary(summary: dict) -> str:
    """The readable summary ``invpend sweep`` prints (``--json`` prints ``summary`` itself)."""

    def num(v, fmt=".3g", unit=""):
        return "-" if v is None else f"{v:{fmt}}{unit}"

    s = summary
    in_unit = s.get("input_unit", "N")
    peak = "peak force" if in_unit == "N" else "peak input"
    lines = [f"== sweep {s['name']} ({s['kind']}) ==", f"runs: {s['finished']} of {s['runs']} finished"]
    if s["interrupted"]:
        lines[-1] += " (interrupted)"
    if s["kind"] == "roa":
        lines.append(f"caught means: {s['caught_means']}")
        for key, v in s["region_of_attraction"].items():
            edge = " (at the grid edge: the region is larger)" if v["at_the_grid_edge"] else ""
            lines.append(
                f"  {key:<30} caught {v['caught_fraction_of_grid']:6.1%} of the grid; largest caught |theta0| "
                f"at theta_dot0 = {v['theta_dot0_used']:g}: {v['largest_caught_abs_theta0_at_theta_dot_0']:.3g} rad"
                + edge
            )
    elif s["kind"] == "robustness":
        lines.append(f"caught (upright, cart stopped): {num(s['stable_fraction'], '.1%')}")
        for key, label, unit in (("settling_time_percentiles", "settling time", " s"),
                                 ("peak_force_percentiles", peak, f" {in_unit}")):  # fmt: skip
            q = s.get(key)
            if q:
                lines.append(
                    f"  {label:<14} p5 {q['p5']:.3g}{unit}, median {q['p50']:.3g}{unit}, p95 {q['p95']:.3g}{unit}"
                )
        sens = s["sensitivity"]
        rho = ", ".join(f"{k} {num(v, '+.2f')}" for k, v in sens["spearman_rho_with_settling_time"].items())
        lines.append(f"  rank correlation with settling time: {rho}; matters most: {sens['matters_most'] or '-'}")
        lv = s["linear_view"]
        if "samples" in lv:
            lines.append(
                f"  linear view ({lv['samples']} samples): stable {num(lv['linearly_stable_fraction'], '.1%')}, "
                f"{_median_gain_margin(lv['gain_margin_median'])}, phase margin median "
                f"{num(lv['phase_margin_deg_median'], '.3g', ' deg')} "
                f"(min {num(lv['phase_margin_deg_min'], '.3g', ' deg')})"
            )
        else:
            lines.append(f"  linear view: {lv['note']}")
    else:
        lines.append(f"grid: {' x '.join(f'{k} ({len(v)})' for k, v in s['axes'].items())}; "
                     f"caught {num(s['stable_fraction'], '.1%')}")  # fmt: skip
        best = s.get("best")
        if best is None:
            lines.append("  best: none (no caught run settled within the bands)")
        else:
            at = ", ".join(f"{k} = {best[k]:g}" for k in s["grid"])
            lines.append(
                f"  best: {at}: settling {best['settling_time']:.3g} s, {peak} {best['peak_force']:.3g} {in_unit}"
                + (" (at the grid edge)" if best["at_the_grid_edge"] else "")
            )
    lines += [f"warning: {w}" for w in s.get("warnings", ())]
    return "\n".join(lines)


#: the rank correlations of a robustness sweep use its first runs (a bounded sample)
SENSITIVITY_RUNS = 200_000


def _sensitivity(result: SweepResult) -> dict:
    """Spearman rank correlation of each parameter's relative error (and of |theta0| when it varies)
    with the settling time (a failed run counts as the slowest), over the first SENSITIVITY_RUNS
    runs; the one that matters most has the largest |rho|."""
    from scipy.stats import spearmanr

    job = result.job
    nominal = job.extra["nominal"]
    keys = list(job.extra["spread"]) + (["theta0"] if isinstance(job.extra["theta0"], list) else [])
    got: dict = {k: [] for k in [*keys, "caught", "settling_time"]}
    have = 0
    for _, cols in result.chunks(list(got)):
        if have >= SENSITIVITY_RUNS:
            break
        take = min(SENSITIVITY_RUNS - have, len(cols["caught"]))
        for k in got:
            got[k].append(cols[k][:take])
        have += take
    cols = {k: np.concatenate(v) if v else np.zeros(0) for k, v in got.items()}
    n = have
    badness = np.where(cols["caught"].astype(bool), np.nan_to_num(cols["settling_time"].astype(float),
                       nan=job.duration), 2 * job.duration)  # fmt: skip
    out = {}
    for k in keys:
        values = cols[k].astype(float)
        rel = np.abs(values) if k == "theta0" else values / max(getattr(nominal, k), 1e-12) - 1.0
        varies = n > 2 and np.ptp(rel) > 0 and np.ptp(badness) > 0  # else rho is undefined
        rho = spearmanr(rel, badness).statistic if varies else float("nan")
        out[k] = None if not np.isfinite(rho) else float(rho)
    # the parameter that matters most (the initial angle, when it varies, is reported but not ranked)
    ranked = [k for k, v in sorted(out.items(), key=lambda kv: -abs(kv[1] or 0.0)) if v is not None and k != "theta0"]
    return {"spearman_rho_with_settling_time": out, "matters_most": ranked[0] if ranked else None,
            "runs_used": n}  # fmt: skip


def _median_gain_margin(gm) -> str:
    """The median gain margin in words and dB ("lower gain margin median 0.479 (-6.39 dB)"), or "-"."""
    if gm is None or gm == float("inf"):
        return "gain margin median -" if gm is None else "gain margin median inf (no phase crossover)"
    return gain_margin_text(gm).replace(" margin ", " margin median ", 1)


def _linear_view(job: Job, n: int, limit: int = 300) -> dict:
    """Closed-loop eigenvalues and the margins of the loop broken at the plant input, for the first samples."""
    import control

    ctrl = job.blocks[0][2]
    if ctrl.n_states or ctrl.kind != "state-feedback":
        return {"note": "margins computed for static state feedback only"}
    K = -ctrl.Dc[:4].reshape(1, 4)
    gm, pm, slowest = [], [], []
    rows = job.rows(0, min(n, limit)) if n else None
    for par in [] if rows is None else rows.pars:
        p = job.extra["nominal"].replace(**dict(zip(PARAMETER_NAMES, map(float, par))))
        lin = linear.matrices(p, input=job.input, motor=job.motor)
        A, B = lin.A, lin.B
        slowest.append(float(np.max(np.linalg.eigvals(A - B @ K).real)))
        if slowest[-1] >= 0:
            continue  # margins only mean something for a loop that is stable
        g, ph, _, _ = control.margin(control.ss(A, B, K, 0.0))
        gm.append(float(g))
        pm.append(float(ph))
    gm_a, pm_a = np.array(gm), np.array(pm)
    if not slowest:
        return {"samples": 0}
    return {
        "samples": len(slowest),
        "linearly_stable_fraction": float(np.mean(np.array(slowest) < 0)),
        "slowest_closed_loop_pole_real_part": {"max": max(slowest), "median": float(np.median(slowest))},
        "loop_broken_at_plant_input": "L(s) = K (sI - A)^-1 B",
        "gain_margin_note": "over the linearly stable samples; the open loop is unstable, so the loop stays stable "
        "for gain factors above the lower gain margin (below 1): gain_margin is that lower factor",
        "gain_margin_median": float(np.median(gm_a[np.isfinite(gm_a)])) if np.isfinite(gm_a).any() else None,
        "phase_margin_deg_median": float(np.median(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
        "phase_margin_deg_min": float(np.min(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
    }


def figure_grid(result: SweepResult, block: int, columns, limit: int = 400, partial: bool = False) -> dict | None:
    """A block's grid of ``columns`` for a figure, at most ``limit`` points a side (every k-th point
    of a finer grid): bounded whatever the grid's size.  None if the block is not finished, unless
    ``partial`` (then unfinished points are NaN)."""
    x = result.job.extra
    ax0, ax1 = (x["theta"], x["theta_dot"]) if result.job.kind == "roa" else tuple(x["axes"].values())
    s0, s1 = -(-ax0.size // limit), -(-ax1.size // limit)
    i0, i1 = np.arange(0, ax0.size, s0), np.arange(0, ax1.size, s1)
    start, stop = result.job.blocks[block][:2]
    grids = {c: np.full((i0.size, i1.size), np.nan) for c in columns}
    seen = 0
    for a, cols in result.chunks(columns):
        if a >= stop or a + len(cols[columns[0]]) <= start:
            continue
        k = np.arange(a, a + len(cols[columns[0]])) - start
        i, j = k // ax1.size, k % ax1.size
        pick = (i % s0 == 0) & (j % s1 == 0)
        seen += len(k)
        for c in columns:
            grids[c][i[pick] // s0, j[pick] // s1] = cols[c][pick].astype(float)
    if seen < stop - start and not partial:
        return None
    return {"axes": (ax0[i0], ax1[i1]), **grids}


def histogram(result: SweepResult, column: str, bins: int = 30):
    """(counts, edges) of a column over the caught runs, in two passes (range, then counts)."""
    values = result.column(column, (("caught",), lambda c: c["caught"].astype(bool)))
    lo, hi = math.inf, -math.inf
    for v in values():
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    if lo > hi:
        return np.zeros(bins), np.linspace(0.0, 1.0, bins + 1)
    counts = np.zeros(bins)
    edges = None
    for v in values():
        c, edges = np.histogram(v[np.isfinite(v)], bins=bins, range=(lo, hi))
        counts += c
    return counts, edges


__all__ = ["summarize", "table"]
