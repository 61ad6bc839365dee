"""The search: scipy's differential evolution over the free entries, a whole population per call
(``vectorized=True``), seeded, then the best candidates checked again on the scenario's own grid.

Infeasible candidates score above every feasible one (their summed relative violation, > 0,
against the squashed objective, < 0), so the search first finds the requirements, then the objective.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .evaluate import Evaluation, Evaluator
from .problem import Problem, RequirementError

#: how many of the final population's best are checked on the scenario's output grid
FINALISTS = 6


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What the search found.

    Attributes
    ----------
    y : ndarray (d,)
        The chosen point (search coordinates).
    evaluation : Evaluation
        Its final verdict (one candidate), on the scenario's output grid.
    evaluations : int
        Candidate designs evaluated.
    simulations : int
        Nonlinear runs made.
    history : list of dict
        Per generation: evaluations so far, best score, feasible share, best objective among the feasible.
    seconds : float
        Wall time of the search [s].
    message : str
        The optimiser's reason to stop.
    """

    y: np.ndarray
    evaluation: Evaluation
    evaluations: int
    simulations: int
    history: list
    seconds: float
    message: str

    @property
    def feasible(self) -> bool:
        """Whether the chosen design meets every requirement."""
        return bool(self.evaluation.feasible[0])


def _sizes(problem: Problem) -> tuple[int, int]:
    """(popsize multiplier, maxiter) that spend at most the budget."""
    t, d = problem.spec.tune, len(problem.free)
    popsize = max(1, min(t.popsize, t.budget // (2 * d)))
    pop = max(5, popsize * d)  # scipy's smallest population
    return popsize, max(1, t.budget // pop - 1)


def search(problem: Problem, *, seed: int | None = None, client=None, progress=None) -> Outcome:
    """Tune ``problem``: differential evolution within the budget, then the finalists verified.

    Parameters
    ----------
    problem : Problem
        The laid-out tune file.
    seed : int, optional
        The search's seed (default: ``tune.seed``).
    client : distributed.Client, optional
        Run the batches' chunks on Dask.
    progress : tqdm.tqdm, optional
        Advanced by the candidates evaluated.

    Returns
    -------
    Outcome
    """
    from scipy.optimize import differential_evolution

    t0 = time.perf_counter()
    ev = Evaluator(problem, client)
    history: list = []
    seen = {"best": np.inf, "feasible": 0, "n": 0, "objective": np.inf}

    def scores(Yt):
        e = ev(Yt.T)
        seen["feasible"] += int(e.feasible.sum())
        seen["n"] += e.feasible.size
        if e.feasible.any():
            seen["objective"] = min(seen["objective"], float(e.objective[e.feasible].min()))
        seen["best"] = min(seen["best"], float(e.score.min()))
        if progress is not None:
            progress.update(e.feasible.size)
        return e.score

    def generation(intermediate_result):
        best = seen["objective"] if np.isfinite(seen["objective"]) else None
        share = seen["feasible"] / max(1, seen["n"])
        history.append(
            {"evaluations": ev.evaluations, "best_score": seen["best"], "feasible_share": share,
             "best_feasible_objective": best}
        )  # fmt: skip
        seen["feasible"] = seen["n"] = 0

    popsize, maxiter = _sizes(problem)
    res = differential_evolution(
        scores,
        problem.bounds(),
        vectorized=True,
        updating="deferred",
        rng=np.random.default_rng(problem.spec.tune.seed if seed is None else seed),
        popsize=popsize,
        maxiter=maxiter,
        tol=problem.spec.tune.tol,
        polish=False,
        init="latinhypercube",
        x0=problem.start(),
        callback=generation,
        integrality=[f.integer for f in problem.free] if any(f.integer for f in problem.free) else None,
    )
    if ev.stable == 0:  # nothing was ever run: there is no closest design to report
        kind = problem.spec.controller.type
        why = (": an angle PID leaves the cart's position a closed-loop pole at s = 0 for any gains (it drifts); "
               "a 'double-pid' feeds the cart back too" if kind == "pid" else ": widen [tune].bounds")  # fmt: skip
        raise RequirementError(
            f"none of the {ev.evaluations} designs tried within [tune].bounds gives a stable closed loop on the "
            f"nominal linear model{why}"
        )
    order = np.argsort(res.population_energies, kind="stable")[:FINALISTS]
    finalists = res.population[order]
    fin = ev(finalists, final=True)
    ok = np.flatnonzero(fin.feasible)
    # the best on the fine grid among those that pass there; if none does, the closest
    k = ok[np.argmin(fin.score[ok])] if ok.size else int(np.argmin(fin.score))
    one = Evaluation(
        {key: v[k : k + 1] for key, v in fin.values.items()},
        {key: v[k : k + 1] for key, v in fin.slack.items()},
        *(getattr(fin, f.name)[k : k + 1] for f in dataclasses.fields(Evaluation)[2:]),
    )
    return Outcome(finalists[k], one, ev.evaluations, ev.simulations, history, time.perf_counter() - t0, res.message)
