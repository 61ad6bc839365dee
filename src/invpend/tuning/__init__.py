"""Tuning to requirements: a controller's free gains or weights searched until the loop meets a
requirement sheet on the nonlinear plant with its saturation, over a family of plants.

An application layer above :mod:`invpend.design` and :mod:`invpend.sim`: a tune file (a scenario
with ``[tune]`` and ``[requirements]``, :mod:`invpend.specs.tune_spec`) becomes a
:class:`~invpend.tuning.problem.Problem`; :func:`invpend.tuning.search.search` runs scipy's
differential evolution on it, a whole population per batch of the engine (a linear MPC's
candidates through the Python sampled loop instead, :mod:`invpend.tuning.sampled`).
:func:`judge` judges one given design against a sheet as the tuner judges its tuned one.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["judge", "load", "shipped", "tune"]


def shipped() -> dict[str, Path]:
    """The tune files shipped with invpend (``data/tune``), by name."""
    from ..specs.files import package_files

    return package_files("tune")


def load(path_or_name) -> tuple[object, dict]:
    """A tune file, or a shipped one by name: (TuneSpec, the data as parsed with its name).

    Parameters
    ----------
    path_or_name : str or pathlib.Path
        A TOML file or a name from :func:`shipped`.

    Returns
    -------
    tuple of (TuneSpec, dict)

    Raises
    ------
    invpend.specs.base.ScenarioError
        With the file's name and the first problem.
    """
    from ..specs.base import ScenarioError
    from ..specs.files import read_toml
    from .problem import parse

    data, path = read_toml(path_or_name, shipped(), "tune file", "shipped tune files")
    try:
        return parse(data, path.stem)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None


def _spec(spec) -> tuple[object, dict]:
    """(TuneSpec, data) of a tune file, a shipped name, parsed data or a TuneSpec."""
    from ..specs.tune_spec import TuneSpec
    from . import problem as pm

    if isinstance(spec, TuneSpec):
        return spec, spec.model_dump(mode="json", exclude_none=True)
    if isinstance(spec, dict):
        return pm.parse(spec)
    return load(spec)


def judge(spec, controller: dict | None = None):
    """Judge one design against a tune file's requirement sheet, as ``invpend tune`` judges its tuned design.

    The same evaluation as the tuner's final check (:func:`invpend.tuning.evaluate.judge_design`): the nonlinear,
    saturated runs on every plant sample of ``requirements.robust`` on the scenario's output grid (the
    worst case, or the stated quantile), the largest caught angle to its fine bisection, the margins and
    damping on the nominal plant's linear model; each requirement's verdict as ``summary.json`` lists it.
    No search is run: ``[tune]`` names the free entries ``controller`` may set by name.

    Parameters
    ----------
    spec : str, pathlib.Path, dict or TuneSpec
        A tune file (or a shipped one's name), its parsed data, or the validated spec; its
        ``[controller]`` table is the design judged.
    controller : dict, optional
        Values to set in that table first: by the free entries' names (``{"q_diag[0]": 12.5}``,
        ``{"angle.kp": 80.0}``: ``summary.json``'s ``tuned`` as it is), or as [controller] keys
        (``{"q_diag": [10, 1, 100, 1]}``, ``{"angle": {"kp": 80.0}}``, merged key by key).

    Returns
    -------
    invpend.tuning.evaluate.Judgement
        ``requirements`` (per requirement: ``worst_case``, ``bound``, ``slack``, ``relative_slack``, ``met``,
        ``over``, ...), ``met``, and the evaluation itself.

    Raises
    ------
    invpend.specs.base.ScenarioError
        For a malformed tune file or controller table (a design that fails).
    invpend.tuning.problem.RequirementError
        For a requirement that cannot be computed for its controller or scenario.

    Examples
    --------
    >>> import json, invpend.tuning as tuning                                    # doctest: +SKIP
    >>> summary = json.load(open("out/summary.json"))                          # doctest: +SKIP
    >>> tuning.judge("tune-lqr-track", summary["tuned"]).met               # doctest: +SKIP
    True
    """
    from ..design.build import build
    from ..specs.base import validate
    from ..specs.scenario_spec import ScenarioSpec
    from . import problem as pm
    from .evaluate import judge_design

    pr = pm.problem(*_spec(spec))
    data = {**pr.data, "controller": pr.table_with(controller or {})}
    ctrl, _ = build(validate(ScenarioSpec, data, top="the judged scenario"))  # as the search designs its points
    return judge_design(pr, ctrl)


def tune(spec, *, seed: int | None = None, client=None, progress=None):
    """Tune a controller to a requirement sheet on the nonlinear plant, over a family of plants.

    The free entries of ``[tune].bounds`` are searched by scipy's differential evolution (seeded,
    a whole population per batch of the engine; a linear MPC's runs go through the Python sampled
    loop, and its margins and damping are its unconstrained law's); requirements of the linear model (margins,
    damping) are checked first and prune a candidate before it is simulated; the time-domain ones
    hold on every plant of ``requirements.robust`` (or its quantile), nonlinear, saturated.

    Parameters
    ----------
    spec : str, pathlib.Path, dict or TuneSpec
        A tune file (or a shipped one's name), its parsed data, or the validated spec.
    seed : int, optional
        The search's seed (default: ``tune.seed``); the same seed gives the same design.
    client : distributed.Client, optional
        Run the batches' chunks on Dask (the same result as locally).
    progress : tqdm.tqdm, optional
        Advanced by the candidates evaluated.

    Returns
    -------
    invpend.tuning.result.TuneResult
        The tuned design (met or the closest), each requirement's verdict, the history.

    Raises
    ------
    invpend.specs.base.ScenarioError
        For a malformed tune file.
    invpend.tuning.problem.RequirementError
        For a requirement that cannot be computed for its controller or scenario.
    """
    from ..app.scenarios import from_spec
    from ..specs.base import validate
    from ..specs.scenario_spec import ScenarioSpec
    from . import problem as pm
    from .evaluate import Evaluator
    from .result import TuneResult
    from .search import search

    s, data = _spec(spec)
    pr = pm.problem(s, data)
    from threadpoolctl import threadpool_limits

    seed = s.tune.seed if seed is None else int(seed)
    # the designs' linear algebra is 4x4 to 8x8: BLAS threads only spin against the engine's threads
    # (scipy's Riccati solve took 30 ms instead of 0.1 ms with them)
    with threadpool_limits(limits=1, user_api="blas"):
        outcome = search(pr, seed=seed, client=client, progress=progress)
    scenario = from_spec(validate(ScenarioSpec, pr.scenario_data(outcome.y), top="the tuned scenario"))
    ev = Evaluator(pr)
    responses = ev.runs.simulate([scenario.loop.controller], pr.plants, pr.z0, min(ev.fine_n_out, 2001))
    return TuneResult(pr, outcome, seed, scenario, responses)
