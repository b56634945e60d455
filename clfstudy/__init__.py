"""clfstudy: batch studies of a canonical-Lyapunov-function tracking controller.

A study runs every case twice, on the simplified model (1)-(3) and on the full
model (1)-(2), under the same control laws (10) and (12), and measures whether
the simplified model is adequate.

The library in four calls (each validates its input with the rules and messages of
the study file, and is the function the command line calls):

* :func:`simulate` — one closed loop of a (partial) case tree -> a :class:`RunResult`;
* :func:`run_pair` — what a study computes for one case (both runs, their rows, the pair's
  metrics and verdict), in memory;
* :func:`load_study` — a study file -> a validated, expanded :class:`Study`;
* :func:`run_study` — every case of a study, stored in a results directory;
* :func:`load` — a results directory -> :class:`Results` (``.runs``, ``.pairs``,
  ``.trajectories(...)``, pandas frames with ``attrs["units"]``, ``.to_xarray()``,
  ``.plot_case(case_id)``).

and :func:`diff`, two results directories compared case by case, :func:`canonical_spectrum`, the eigenvalues of the canonical error dynamics' Jacobian
along a simulated run (the canonical diagnostic of the adequacy pairs; T3 and T4 judge the
closed loop's eigenvalues, :func:`closed_loop_eigenvalues`),
:func:`zero_dynamics`, the speed's eigenvalue on the tracking manifold along a run,
:func:`linearize`, :func:`closed_loop_eigenvalues` and :func:`loop_margins`, the frozen-time
linearisation of a closed loop at its own state, its eigenvalues and its loop-at-a-time
stability margins, and
:func:`compiled_rhs` / :func:`rhs_arguments`, the closed loop's compiled right-hand side and
its arguments, for driving it with another integrator.

Modules, in layers: each imports only modules of the layers above it, function-level
imports included; the one exception is this package's own functions above, the entry
points, which load the module they call.

* vocabulary — :mod:`.shortrepr` (the reprs' length rule), :mod:`.interrupts` (Ctrl-C and
  SIGTERM at safe points), :mod:`.version` (the package version, the kernel and metric hashes of the
  code), :mod:`.trajectory` (the state order, the model names, :class:`RunResult`),
  :mod:`.leaves` (the table of inputs: one row per leaf of the case tree);
* physics — :mod:`.sim` (the aircraft and :class:`CaseParams`, the wind, the two plants, the
  control law, the integrators and the compiled engine, the canonical Jacobian, the speed's zero
  dynamics, the frozen-time linearisation and its loop margins, the SciPy reference: its docstring
  lists its modules);
* metrics — :mod:`.adequacy` (the metrics of a pair of trajectories, the run outcomes and the
  pair's verdict), :mod:`.runsummary` (the per-run figures of runs.parquet), :mod:`.probability`
  (each loss event's probability over a sampled study, with its exact interval);
* the study — :mod:`.inputs` (the flat input columns of runs and pairs), :mod:`.study` (a
  study file -> validated cases with stable ids; it validates against the registries of
  the layers above: model names, turbulence presets, metric tolerances and channels),
  :mod:`.studyschema` (its JSON Schema);
* storage — :mod:`.store` (the results directory: it reads and writes, and knows nothing of the
  simulation; the recomputation of unstored samples is handed to it by :func:`load`);
* running — :mod:`.run` (one case, the batches, the backends, resume, recomputation, refinement,
  sensitivity and the search for the worst case: its docstring lists its modules);
* output — :mod:`.report` (the figures, the PDF and the HTML page), :mod:`.casework` (one
  stored case again: rerun, show), :mod:`.notebook` (the results that draw a case's page),
  :mod:`.diff` (two results directories compared), :mod:`.docgen` (the generated reference tables of
  docs/), :mod:`.cli` (the commands).

Example
-------
>>> import clfstudy
>>> run = clfstudy.simulate({"aircraft": {"CY_dm": 0.3}}, model="full")
>>> run.status
'completed'
"""
from __future__ import annotations

import difflib
import os
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from . import interrupts as _interrupts

if _interrupts.is_program_start():  # the clfstudy program: its signal handlers before any import
    _interrupts.start_program()

from .version import __version__  # noqa: E402 - after the program's signal handlers

if TYPE_CHECKING:  # the heavy modules load when a function is called, not on import
    import numpy as np

    from .sim.aircraft import CaseParams
    from .run.pipeline import CaseOutcome
    from .run.runner import StudySummary
    from .notebook import StudyResults
    from .study import Case, Study
    from .sim.rhs import RhsArguments
    from .sim.linear import Linearization
    from .sim.margins import LoopMargins
    from .trajectory import RunResult

__all__ = ["__version__", "simulate", "run_pair", "load_study", "run_study", "load", "diff",
           "canonical_spectrum",
           "zero_dynamics", "linearize", "closed_loop_eigenvalues", "loop_margins", "dryden",
           "compiled_rhs", "rhs_arguments"]

# bound here, first, so that importing the module clfstudy.diff later cannot replace the function
from .diff import diff  # noqa: E402 - light: numpy and the store load when it is called


def simulate(case: Mapping[str, Any] | CaseParams | None = None, model: str = "full", *,
             rtol: float | None = None, atol: float | None = None, max_steps: int | None = None,
             h_max: float | None = None, first_step: float = 0.0, method: str | None = None,
             outputs: str = "all") -> RunResult:
    """Simulate one closed loop on the case's output grid ``t_k = k dt_out``.

    Parameters
    ----------
    case : mapping, CaseParams or None
        A partial case tree over the nominal data set, with the groups and keys of a
        study file's ``base`` (e.g. ``{"aircraft": {"CY_dm": 0.3}, "engine": {"thrust":
        44000}}``), validated with the study file's rules: an unknown key gets the
        nearest valid name.  None: the nominal case.  A resolved
        :class:`clfstudy.sim.aircraft.CaseParams` is used as it is.
    model : {"simplified", "full"}
        The plant; the controller is the same for both.
    rtol, atol : float, optional
        Override the case's ``simulation.rtol`` / ``simulation.atol`` [-].
    max_steps : int, optional
        Step budget of the run (accepted plus rejected steps); default
        :data:`clfstudy.sim.engine.MAX_STEPS`.
    h_max : float, optional
        Largest step [s]; default :data:`clfstudy.sim.engine.MAX_STEP`.
    first_step : float
        First step of each thrust segment [s]; 0 chooses it automatically.
    method : {"auto", "dop853", "dp5"}, optional
        Override the case's ``simulation.method``: DOP853 (8th order), Dormand-Prince 5(4), or
        auto (the default: DOP853, Dormand-Prince 5(4) in turbulence).
    outputs : {"all", "states"}
        Every trajectory column (default), or ``t`` and the six states alone (no controller
        columns: cheaper when only the states are needed).

    Returns
    -------
    RunResult
        ``status`` (completed | departed | solver_failed), ``message``, ``n_rhs``, ...,
        the trajectory columns (SI, radians; :meth:`RunResult.to_pandas`).

    Raises
    ------
    clfstudy.study.StudyError
        An invalid case tree (the message names the key, what came and the fix).
    ValueError
        An unknown model, or a tolerance that is not a positive number.
    """
    from .sim import engine
    from .sim.aircraft import CaseParams as _CaseParams
    from .study import check_case
    from .trajectory import MODELS

    if model not in MODELS:
        near = difflib.get_close_matches(str(model), MODELS, n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"model: unknown model {model!r}; {hint}Allowed: {', '.join(MODELS)}")
    for name, value in (("rtol", rtol), ("atol", atol), ("h_max", h_max)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not value > 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    if isinstance(first_step, bool) or not isinstance(first_step, (int, float)) or first_step < 0:
        raise ValueError(f"first_step: expected a number >= 0, got {first_step!r}")
    methods = ("auto", *engine.METHODS)
    if method is not None and method not in methods:
        near = difflib.get_close_matches(str(method), methods, n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"method: unknown method {method!r}; {hint}Allowed: {', '.join(methods)}")
    if outputs not in ("all", "states"):
        raise ValueError(f"outputs: expected 'all' or 'states', got {outputs!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int)
                                  or max_steps < 1):
        raise ValueError(f"max_steps: expected a positive whole number, got {max_steps!r}")
    tree = case if isinstance(case, _CaseParams) else check_case(case)
    return engine.simulate(tree, model, rtol=rtol, atol=atol,
                           max_steps=engine.MAX_STEPS if max_steps is None else max_steps,
                           h_max=engine.MAX_STEP if h_max is None else h_max,
                           first_step=first_step, method=method, outputs=outputs)


def compiled_rhs() -> Any:
    """The numba function ``f(t, y, p, dy, work)`` the engine integrates (still air, constant thrust).

    Parameters
    ----------
    None

    Returns
    -------
    numba dispatcher
        ``f(t, y, p, dy, work)``: ``t`` [s], ``y`` and ``dy`` float64 arrays (6,) of the state
        (``dy`` written), ``p`` the parameter vector and ``work`` the controller's scratch array,
        both from :func:`rhs_arguments`.  Callable from Python, from numba code, or inside a
        ``numba.cfunc``; see :func:`clfstudy.sim.rhs.compiled_rhs`.
    """
    from .sim.rhs import compiled_rhs as _compiled_rhs

    return _compiled_rhs()


def rhs_arguments(case: Mapping[str, Any] | CaseParams | None = None, model: str = "full") -> RhsArguments:
    """``(y0, p, work, t_out)`` of :func:`compiled_rhs` for a (partial) case tree.

    Parameters
    ----------
    case : mapping, CaseParams or None
        A partial case tree over the nominal data set, validated as :func:`simulate` takes it;
        None: the nominal case.
    model : {"simplified", "full"}
        The plant.

    Returns
    -------
    RhsArguments
        ``y0`` (6,) the initial state, ``p`` the parameter vector, ``work`` the scratch array,
        ``t_out`` the output times [s] (:func:`clfstudy.sim.rhs.rhs_arguments`).

    Raises
    ------
    ValueError
        A case with wind or a thrust schedule (the message names the key and the fix).
    """
    from .sim.rhs import rhs_arguments as _rhs_arguments

    tree = case
    if case is not None and not _is_params(case):
        from .study import check_case

        tree = check_case(case)
    return _rhs_arguments(tree, model)


def _is_params(case: Any) -> bool:
    from .sim.aircraft import CaseParams as _CaseParams

    return isinstance(case, _CaseParams)


def run_pair(case: Mapping[str, Any] | Case | None = None, *, tolerances: Mapping[str, float] | None = None,
             channels: Sequence[str] | None = None, adequacy: bool = True,
             margins: bool = True) -> CaseOutcome:
    """Both runs of one case, their rows and the pair's metrics and verdict, in memory.

    This is the computation a study does for each of its cases (the same function,
    :func:`clfstudy.run.pipeline.run_case`, on the case a study file's ``base`` would give), so
    its rows equal the rows a one-case study stores; nothing is written.

    Parameters
    ----------
    case : mapping, clfstudy.study.Case or None
        A partial case tree over the nominal data set, as :func:`simulate` takes it
        (validated with the study file's rules); None: the nominal case.  A case of a
        study (``study.cases[i]``, already validated) is run as it is.
    tolerances : mapping, optional
        Adequacy tolerances over the defaults, as a study file's ``adequacy.tolerances``
        (e.g. ``{"theta_deg": 1.5}``, in each tolerance's unit).
    channels : sequence of str, optional
        The verdict channels, as ``adequacy.channels``; default the study's default.
    adequacy : bool
        False runs both models without the adequacy metrics (no pair row), as a study with
        ``adequacy: {enabled: false}``.
    margins : bool
        False leaves the runs' loop margins null, as ``adequacy: {margins: false}`` (the
        closed-loop eigenvalues are computed either way).

    Returns
    -------
    clfstudy.run.pipeline.CaseOutcome
        ``case_id`` (the id a study gives this case), ``runs`` (one row of runs.parquet per
        model, a dict), ``pair`` (the row of pairs.parquet, with ``verdict``; None when
        ``adequacy`` is False), ``trajectories`` (model -> :class:`RunResult`) and
        ``verdict``.  A run that fails is a row with its status and message, never an
        exception.

    Raises
    ------
    clfstudy.study.StudyError
        An invalid case tree, tolerance or channel (the message names the key and the fix).

    Examples
    --------
    >>> import clfstudy
    >>> out = clfstudy.run_pair({"aircraft": {"CY_dm": 0.3}})
    >>> [row["model"] for row in out.runs]
    ['simplified', 'full']
    >>> out.verdict in clfstudy.adequacy.VERDICTS
    True
    """
    from .run.pipeline import run_case
    from .study import Case as _Case
    from .study import check_case, make_case
    from .study.messages import Context
    from .study.sections import check_adequacy
    from .trajectory import MODELS

    settings: dict[str, Any] = {"enabled": adequacy}
    if tolerances is not None:
        settings["tolerances"] = tolerances
    if channels is not None:
        settings["channels"] = channels
    tols, chans, enabled = check_adequacy(Context("run_pair"), settings)
    one = case if isinstance(case, _Case) else make_case(check_case(case), 0)
    if not isinstance(margins, bool):
        raise ValueError(f"margins: expected True or False, got {margins!r}")
    return run_case(one, models=MODELS, tolerances=tols, channels=chans, adequacy=enabled, margins=margins)


def load_study(path: str | os.PathLike, *,
               overrides: Mapping[str, Any] | Sequence[str] | None = None) -> Study:
    """Read, validate and expand a study file (YAML).

    Parameters
    ----------
    path : str or os.PathLike
        The study file.
    overrides : mapping or sequence of str, optional
        Applied before validation with the rules of ``clfstudy run STUDY PATH=VALUE``: dotted
        path -> value (``{"aircraft.CY_dm": 0.5}`` sets it for every case and removes its axis,
        ``{"engine.thrust": [44748, 45652]}`` makes an axis, ``{"simulation": {"t_end": 10.0}}``
        merges key by key), or ``"PATH=VALUE"`` texts.  ``Study.source_text`` is then the merged
        study (what the results directory's ``study.yaml`` stores).

    Returns
    -------
    Study
        ``.cases`` (each with ``case_id``, ``tree``, ``inputs``), ``.axes``, ``.models``.

    Raises
    ------
    clfstudy.study.StudyError
        Naming the YAML path (and line), what came, what is allowed and the fix.
    """
    from .study import load_study as _load_study

    return _load_study(path, overrides=overrides)


def run_study(study: Study | str | os.PathLike, out_dir: str | os.PathLike | None = None, *,
              jobs: int | None = None, backend: str = "loky", scheduler: str | None = None,
              force: bool = False, on_batch: Callable[[Any], Any] | None = None) -> StudySummary:
    """Run every case of a study and store the results (resuming finished cases).

    Parameters
    ----------
    study : Study, str or os.PathLike
        A study (:func:`load_study`) or the path of a study file.
    out_dir : str or os.PathLike, optional
        The results directory; default ``results/<name>``.
    jobs : int, optional
        Processes that run cases; default all cores.
    backend : {"loky", "dask", "serial"}
        How cases run in parallel (:data:`clfstudy.run.executors.BACKENDS`).
    scheduler : str, optional
        The address of a running dask scheduler (``backend="dask"``).
    force : bool
        Delete the results of another study found in ``out_dir`` and start over.
    on_batch : callable, optional
        Called with a :class:`clfstudy.run.runner.Progress` at the start, after every batch and
        when a refinement round adds cases (e.g. to draw a progress bar); the library
        itself prints nothing.

    Returns
    -------
    StudySummary
        ``counts`` by status, ``exit_code`` (1 when a run failed: solver_failed or error; 0
        otherwise, departed runs included), ``out_dir``.

    Raises
    ------
    clfstudy.study.StudyError
        An invalid study file or a case whose initial state has no solution.
    clfstudy.run.runner.RunOptionError
        An invalid option.
    clfstudy.store.ResultsError
        ``out_dir`` holds another study's results (without ``force``) or is busy.
    """
    from pathlib import Path

    from .run.runner import run_study as _run_study

    if isinstance(study, (str, os.PathLike)):
        study = load_study(study)
    out = Path("results") / study.name if out_dir is None else Path(out_dir)
    return _run_study(study, out, jobs=jobs, backend=backend, scheduler=scheduler, force=force,
                      on_batch=on_batch)


def load(path: str | os.PathLike) -> StudyResults:
    """Open a results directory.

    Parameters
    ----------
    path : str or os.PathLike
        A results directory written by :func:`run_study` (or ``clfstudy run``).

    Returns
    -------
    clfstudy.notebook.StudyResults
        A :class:`clfstudy.store.Results`: ``.runs`` (one row per run), ``.pairs`` (one row
        per case, or None for a single-model study), ``.manifest``, ``.trajectories(case_id=...,
        model=..., columns=...)``, every frame with ``attrs["units"]`` (column -> unit);
        ``.to_xarray()`` (a grid study's trajectories on its axes, with xarray installed) and
        ``.plot_case(case_id)`` (the report's case page as a matplotlib Figure).

    Raises
    ------
    clfstudy.store.ResultsError
        ``path`` is not a results directory.
    """
    from .notebook import StudyResults
    from .run.recompute import recompute_trajectories

    return StudyResults(path, recompute=recompute_trajectories)


def canonical_spectrum(case: Mapping[str, Any] | CaseParams | None, model: str,
                       times: Sequence[float] | np.ndarray) -> np.ndarray:
    """Eigenvalues of the canonical Jacobian J_e of one closed loop at ``times``.

    Parameters
    ----------
    case : mapping, CaseParams or None
        As :func:`simulate` takes it (a partial case tree over the nominal, validated).
    model : {"simplified", "full"}
    times : sequence of float
        Times [s] within ``[0, t_end]`` of the case.

    Returns
    -------
    numpy.ndarray of complex, shape (len(times), 4)
        Sorted by real part [1/s]; a row of NaN where the time is not valid (a limit
        active or phi infeasible) or not reached.  See
        :func:`clfstudy.sim.canonical.canonical_spectrum`.
    """
    from .sim.aircraft import CaseParams as _CaseParams
    from .sim.canonical import canonical_spectrum as _canonical_spectrum
    from .study import check_case

    tree = case if isinstance(case, _CaseParams) else check_case(case)
    return _canonical_spectrum(tree, model, times)


def zero_dynamics(case: Mapping[str, Any] | CaseParams | None, model: str,
                  times: Sequence[float] | np.ndarray) -> np.ndarray:
    """The zero-dynamics eigenvalue of the speed, ``lambda_zd = d v' / d v`` on the tracking
    manifold, along one simulated closed loop at ``times``.

    On the manifold ``{e = 0}`` (theta on its reference, pitch held, q = 0) the controls that
    keep it invariant are solved from the model's own theta and pitch-moment equations, and
    the speed obeys ``v' = A1`` with them; ``exp(integral of lambda_zd dt)`` is how much the
    design multiplies a speed error over that time.

    Parameters
    ----------
    case : mapping, CaseParams or None
        As :func:`simulate` takes it (a partial case tree over the nominal, validated).
    model : {"simplified", "full"}
    times : sequence of float
        Times [s] within ``[0, t_end]`` of the case.

    Returns
    -------
    numpy.ndarray of float, shape (len(times),)
        lambda_zd [1/s], evaluated at the run's own ``(t, v(t), h(t))``; NaN where the
        manifold controls have no solution within the limits, or the run stopped before
        the time.  See :func:`clfstudy.sim.zerodyn.zero_dynamics`.

    Examples
    --------
    >>> import clfstudy
    >>> lam = clfstudy.zero_dynamics(None, "simplified", [1.0, 15.0])
    >>> bool((lam > 0).all())  # the speed is unstable on the manifold of the nominal case
    True
    """
    from .sim.aircraft import CaseParams as _CaseParams
    from .study import check_case
    from .sim.zerodyn import zero_dynamics as _zero_dynamics

    tree = case if isinstance(case, _CaseParams) else check_case(case)
    return _zero_dynamics(tree, model, times)


def _case_params(case: Any) -> CaseParams:
    # what the physics functions take: a resolved case, from a (partial) tree, a study's Case or
    # resolved params
    from .sim.aircraft import CaseParams as _CaseParams
    from .sim.aircraft import resolve
    from .study import Case as _Case
    from .study import check_case

    if isinstance(case, _CaseParams):
        return case
    if isinstance(case, _Case):
        return resolve(case.tree)
    return resolve(check_case(case))


def linearize(case: Mapping[str, Any] | CaseParams | Case | None, model: str, t: float) -> Linearization:
    """The frozen-time linearisation of one closed loop at its own state at time ``t``.

    The case is simulated up to ``t`` (its own tolerances, thrust and wind) and the closed loop
    ``x' = f(t, x, u(t, x))`` is differenced at ``(t, x(t))`` with t held (central differences
    scaled per state, :mod:`clfstudy.sim.linear`).

    Parameters
    ----------
    case : mapping, CaseParams, clfstudy.study.Case or None
        As :func:`simulate` takes it (a partial case tree over the nominal, validated), or a
        study's case; None: the nominal case.
    model : {"simplified", "full"}
    t : float
        Time [s] within ``[0, t_end]`` of the case.

    Returns
    -------
    clfstudy.sim.linear.Linearization
        ``A`` (6 x 6, the closed-loop matrix; rows and columns ``state_names`` = v, theta,
        alpha, q, h, dP), the open-loop pieces ``A_plant`` (6 x 6, controls held), ``B``
        (6 x 2, columns ``control_names`` = dm, dP_rate) and the law's gains ``K`` (2 x 6), with
        ``A = A_plant + B K`` where ``valid`` (no limit active, phi feasible); ``state``,
        ``controls``, ``eigenvalues`` [1/s].

    Raises
    ------
    clfstudy.study.StudyError
        An invalid case tree.
    ValueError
        An unknown model, or a time that is not finite or outside ``[0, t_end]``.

    Examples
    --------
    >>> import clfstudy
    >>> lin = clfstudy.linearize(None, "simplified", 1.0)
    >>> bool(lin.valid), round(float(lin.eigenvalues.real.max()), 3)  # the speed mode
    (True, 0.106)
    """
    from .sim.linear import linearize as _linearize

    return _linearize(_case_params(case), model, t)


def closed_loop_eigenvalues(case: Mapping[str, Any] | CaseParams | Case | None, model: str,
                            times: Sequence[float] | np.ndarray) -> np.ndarray:
    """Eigenvalues of the frozen closed-loop matrix ``A_cl`` of one closed loop at ``times``.

    Parameters
    ----------
    case : mapping, CaseParams, clfstudy.study.Case or None
        As :func:`linearize` takes it.
    model : {"simplified", "full"}
    times : sequence of float
        Times [s] within ``[0, t_end]`` of the case; any order, repeats allowed.

    Returns
    -------
    numpy.ndarray of complex, shape (len(times), 6)
        Eigenvalues [1/s] of ``A_cl`` at the run's own state, each row sorted by real part
        (then imaginary part); a row of NaN where the time is not valid (a limit active, phi
        infeasible) or the run did not reach it.  ``ln 2 / max Re`` is the time to double of
        the fastest unstable mode.

    Raises
    ------
    clfstudy.study.StudyError
        An invalid case tree.
    ValueError
        An unknown model, or a time that is not finite or outside ``[0, t_end]``.
    """
    from .sim.linear import closed_loop_eigenvalues as _closed_loop_eigenvalues

    return _closed_loop_eigenvalues(_case_params(case), model, times)


def loop_margins(case: Mapping[str, Any] | CaseParams | Case | None, model: str, t: float,
                 loop: str) -> LoopMargins:
    """Loop-at-a-time stability margins of one closed loop at time ``t``.

    The loop ``loop`` is broken at the plant's input, the other loop closed, at the frozen-time
    linearisation :func:`linearize` gives: ``L(s) = -K_l (sI - A_plant - B_o K_o)^-1 B_l``
    (negative-feedback convention, ``l`` the broken control, ``o`` the other), its frequency
    response computed on the state space (:mod:`clfstudy.sim.margins`).

    Parameters
    ----------
    case : mapping, CaseParams, clfstudy.study.Case or None
        As :func:`linearize` takes it.
    model : {"simplified", "full"}
    t : float
        Time [s] within ``[0, t_end]``.
    loop : {"dm", "dP_rate"}
        The control whose loop is broken.

    Returns
    -------
    clfstudy.sim.margins.LoopMargins
        ``gain_margin_upper_db`` (inf where no phase crossover raises it), ``gain_margin_lower_db``
        (-inf where none), ``phase_margin_deg`` (the smallest over the gain crossovers) and its
        ``crossover_rad_s``, ``delay_margin_s`` (min over the gain crossovers of PM / omega),
        ``disk_margin``; all NaN when the time is not valid.

    Raises
    ------
    ValueError
        An unknown model or loop, or a time outside ``[0, t_end]``.
    """
    from .sim.margins import loop_margins as _loop_margins

    return _loop_margins(_case_params(case), model, t, loop)


def dryden(t: Sequence[float] | np.ndarray, *, V: float, h: float, sigma_u: float | None = None,
           sigma_w: float | None = None, intensity: str | None = None, L_u: float | None = None,
           L_w: float | None = None, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Dryden turbulence on the times ``t``: the exact series a case with these settings uses.

    Parameters
    ----------
    t : sequence of float
        Times [s], >= 0.
    V : float
        Airspeed at which the frozen field is passed [m/s] (a case's ``initial.v``).
    h : float
        Altitude of the presets [m] (a case's ``initial.h``).
    sigma_u, sigma_w : float, optional
        rms intensities [m/s]; or give ``intensity``.
    intensity : {"none", "light", "moderate", "severe"}, optional
        A MIL-HDBK-1797 medium/high-altitude preset (probability of exceedance 1e-2, 1e-3,
        1e-5), defined above 2000 ft.
    L_u, L_w : float, optional
        Scale lengths [m]; default 533.4 m.
    seed : int
        Seed of the white noise (``numpy.random.default_rng``).

    Returns
    -------
    u_g, w_g : numpy.ndarray
        Headwind and upward components [m/s] in the flight-path axes.  See
        :func:`clfstudy.sim.wind.dryden` for the algorithm.
    """
    from .sim.wind import dryden as _dryden

    return _dryden(t, V=V, h=h, sigma_u=sigma_u, sigma_w=sigma_w, intensity=intensity, L_u=L_u,
                   L_w=L_w, seed=seed)
