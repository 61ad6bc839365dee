"""Stage code generated from a Runge-Kutta tableau, for the compiled integrators that need it
unrolled (straight-line arithmetic on floats, no arrays, so that a loop of it over rows vectorises).

:func:`stages_source` writes one explicit Runge-Kutta step of a right-hand side ``f(args, y) ->
dy/dt`` on states that are tuples of ``n`` floats: every stage's state as ``y_i + h * (sum_j
a_sj k_j[i])`` over the tableau's non-zero ``a_sj`` in the order of ``j`` (the coefficients as
exact float literals), then each set of weights (the solution's, the error estimators') as the
sums ``sum_j w_j k_j[i]``, also over its non-zero weights.  The arithmetic is the tableau's,
written once; the generated module is committed (numba caches compiled code by source file) and
``tests/test_integrator_core.py`` checks that it is what this writes.

:func:`dp5_lanes_source` writes the Dormand-Prince 5(4) step of ``L`` lanes side by side (the lane
index last, for :mod:`invpend.sim.lanes`) from the tableau :mod:`invpend.sim.dopri5_tableau`, whose
arrays one run's step (:func:`invpend.sim.dopri5.dp_step`) loops over.  Its sums are that loop's,
in its order (:func:`_dp5_sum`): from 0.0, every weight of the row in the order of ``j``, the zero
weights included (a zero times a non-finite stage is NaN, which makes such a step's error norm
non-finite: the step is rejected, as it always was), so each lane's numbers are one run's.

Regenerate after changing a tableau::

    python -m invpend.sim.rkgen     # rewrites src/invpend/sim/_rk_stages.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import dop853_tableau as t
from . import dopri5_tableau as dp5

#: the generated module
TARGET = Path(__file__).with_name("_rk_stages.py")


def _sum(weights, i: int) -> str:
    """sum_j w_j k_j[i] over the non-zero weights, in the order of j."""
    return " + ".join(f"{float(w)!r} * k{j}[{i}]" for j, w in enumerate(weights) if w != 0.0)


def stages_source(name: str, A: np.ndarray, weights: dict[str, np.ndarray], n: int, doc: str) -> str:
    """The source of ``name(f, args, y, h)``: one step of the tableau ``A`` (rows 1.. of the stages),
    returning ``y + h * sum_j b_j k_j`` for the first weights and ``sum_j w_j k_j`` for the others.

    Parameters
    ----------
    name : str
        The function's name.
    A : ndarray, shape (s, s)
        The Runge-Kutta matrix (row 0 all zero: the first stage is f(y)).
    weights : dict of str to ndarray
        Names and weights, each of length >= s: the first the solution's, the rest error estimators'.
    n : int
        The state's length.
    doc : str
        The function's docstring.

    Returns
    -------
    str
        Python source (a function compiled by numba, inlined into its callers).
    """
    s = A.shape[0]
    lines = [
        '@njit(cache=True, inline="always", error_model="numpy")',
        f"def {name}(f, args, y, h):",
        f'    """{doc}"""',
        "    k0 = f(args, y)",
    ]
    for st in range(1, s):
        comps = ", ".join(f"y[{i}] + h * ({_sum(A[st, :st], i)})" for i in range(n))
        lines.append(f"    k{st} = f(args, ({comps}))")
    (first, b), *rest = weights.items()
    lines.append(f"    {first} = (" + ", ".join(f"y[{i}] + h * ({_sum(b[:s], i)})" for i in range(n)) + ")")
    for wname, w in rest:
        lines.append(f"    {wname} = (" + ", ".join(f"{_sum(w[:s], i)}" for i in range(n)) + ")")
    lines.append(f"    return {', '.join(weights)}")
    return "\n".join(lines) + "\n"


def _dp5_sum(weights, k) -> str:
    """0.0 + w_0 k(0) + w_1 k(1) + ...: every weight (zeros included) in the order of j, from 0.0."""
    return " + ".join(["0.0"] + [f"{float(w)!r} * {k(j)}" for j, w in enumerate(weights)])


def _dp5_rows():
    """The DP5 step's rows: (stage index that is f of it or None, target, base or None, weights)."""
    rows = [(s, "y_tmp", True, dp5.RK_A[s, :s]) for s in range(1, dp5.N_STAGES)]
    return [*rows, (dp5.N_STAGES, "y_new", True, dp5.RK_B), (None, "err", False, dp5.RK_E)]


def dp5_lanes_source() -> str:
    """The source of ``dp5_lanes_stages(f, args, Y, K, H, Y_new, Y_tmp, L)``: one Dormand-Prince 5(4)
    step (``K[0]`` given) for ``L`` lanes (Y (n, L), K (7, n, L), a step size H[l] each), the error estimates into
    ``Y_tmp``.  The plant's four rows are summed in one lane loop, the controller states a row at a
    time (one loop per state and coefficient cost four times the arithmetic in loads and stores)."""
    lines = [
        '@njit(cache=True, inline="always", error_model="numpy")',
        "def dp5_lanes_stages(f, args, Y, K, H, Y_new, Y_tmp, L):",
        '    """A Dormand-Prince 5(4) step of L lanes (Y, Y_new, Y_tmp (n, L), K (7, n, L), H (L,) step sizes), lane\n'
        "    by lane dp_step's sums in its order; the error estimates into Y_tmp.  The stage index of each sum\n"
        '    is a constant: with a loop over the stages LLVM left the lane loops inside the sums scalar."""',
        "    n = Y.shape[0]",
        "    y0, y1, y2, y3 = Y[0], Y[1], Y[2], Y[3]",
    ]
    names = {"y_tmp": "Y_tmp", "y_new": "Y_new", "err": "Y_tmp"}
    for stage, target, based, w in _dp5_rows():
        out = names[target]
        lines += [f"    o0, o1, o2, o3 = {out}[0], {out}[1], {out}[2], {out}[3]", "    for l in range(L):"]
        for r in range(4):
            sum_ = _dp5_sum(w, lambda j, r=r: f"K[{j}, {r}, l]")
            lines.append(f"        o{r}[l] = " + (f"y{r}[l] + H[l] * ({sum_})" if based else f"H[l] * ({sum_})"))
        sum_ = _dp5_sum(w, lambda j: f"K[{j}, i, l]")
        lines += [
            "    for i in range(4, n):",
            "        for l in range(L):",
            f"            {out}[i, l] = " + (f"Y[i, l] + H[l] * ({sum_})" if based else f"H[l] * ({sum_})"),
        ]
        if stage is not None:
            lines.append(f"    f({out}, K[{stage}], args)")
    return "\n".join(lines) + "\n"


def module_source() -> str:
    """The generated module: the stages of every tableau that needs them unrolled (DOP853's, and the
    Dormand-Prince 5(4) pair's for lanes)."""
    header = (
        '"""Generated by invpend.sim.rkgen (``python -m invpend.sim.rkgen``) from the tableaux; do not edit:\n'
        'tests/test_integrator_core.py checks this file is what the generator writes."""\n\n'
        "from numba import njit\n\n\n"
    )
    doc = (
        "One DOP853 step of size h of y' = f(args, y) (6-tuples): the 8th-order solution and the\n"
        "    5th- and 3rd-order error estimators' sums (Hairer's coefficients, :mod:`invpend.sim.dop853_tableau`)."
    )
    dop853 = stages_source("dop853_stages", t.A[: t.N_STAGES], {"y1": t.B, "e5": t.E5, "e3": t.E3}, 6, doc)
    return header + "\n\n".join([dop853, dp5_lanes_source()])


def main() -> None:
    """Write the generated stage code to :data:`TARGET` (``python -m invpend.sim.rkgen``)."""
    TARGET.write_text(module_source())
    print(f"wrote {TARGET}")


if __name__ == "__main__":
    main()
