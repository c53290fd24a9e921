"""CasADi plumbing shared by every ``nlpsol``-based solver plugin.

* :func:`casadi_problem` — the NLP as one SX problem.  Its parameter vector
  ``p`` holds the NLP's parameters (scene data, fixed during a solve) and
  then its *live* parameters (the hyperplanes), so the constraints, their
  Jacobian and the Lagrangian's Hessian are plain SX functions that CasADi
  differentiates and evaluates without ever calling back into Python.
* :class:`BufferedSolve` — an ``nlpsol`` called through a CasADi
  ``FunctionBuffer`` bound to preallocated numpy arrays.  CasADi reads the
  parameters through the buffer's pointer at every evaluation, so writing the
  live values into that array after an iteration's hooks is all an update
  takes (:func:`parameters_read_through_buffer` checks it once per process).
  A plain call instead converts its numpy arguments to ``DM`` (0.2-0.4 ms per
  solve) and copies them, which is why parameters cannot change mid-solve
  that way.
* :class:`IterationCallback` — ``nlpsol``'s ``iteration_callback``: runs the
  NLP's iteration hooks with the current primal iterate, then refreshes the
  live values.  It uses ``eval_buffer``: with ``eval`` SWIG wraps its seven
  inputs in ``DM`` objects first, 85 µs per iteration against 16 µs
  (measured, holonomic example, N = 30).
* :class:`ProblemView` — how a solver sees the NLP: as built (the identity),
  or reordered and lifted stage by stage (``sephyr.stages``, for Fatrop).
* :class:`NlpsolSolver` — the built solver the nlpsol plugins share: a
  :class:`BufferedSolve` whose outputs become a ``SolverOutput``.
* :func:`solve_in_rounds` — for solvers whose iterations cannot see the
  hyperplanes move (no callback, or a convergence test on stale constraint
  values): solve, update the hyperplanes at the solution, solve again from
  there, until they stop moving.

Measured against the previous design (a zero-derivative Python ``Callback``
returning the live values inside every function evaluation, wrapped in MX):
that callback ran 3-4 times per iteration, and CasADi's derivatives through
the MX call cost 4-5x the SX ones on the UR5.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from functools import lru_cache

import casadi as ca
import numpy as np

from .errors import ConfigError, PluginFailure, SolverError
from .interfaces import BuiltSolver
from .nlp import NLP, SolverOutput
from .options import Option, non_negative, positive


def casadi_problem(nlp: NLP) -> dict:
    """The ``nlpsol`` problem dict: ``p`` = the NLP's parameters, then its live parameters."""
    live = [lp.symbol for lp in nlp.live]
    if live and ca.depends_on(nlp.objective, ca.vertcat(*live)):
        raise ValueError("live parameters may enter the constraints only, not the objective")
    return {"x": nlp.x, "p": ca.vertcat(nlp.p, *live), "f": nlp.objective, "g": nlp.g}


class LiveValues:
    """One flat vector of every live parameter's current value (call it), joined again only when one changes.

    Providers hand back the very same array until its values change (the
    contract of :meth:`sephyr.nlp.NLP.live_parameter`).  :meth:`moved` says
    whether values a round solved with no longer serve, parameter by
    parameter (each one's ``settled``, by default equality).
    """

    def __init__(self, nlp: NLP):
        self._providers = [lp.value for lp in nlp.live]
        self._settled = [lp.settled for lp in nlp.live]
        sizes = [lp.symbol.numel() for lp in nlp.live]
        self._slices = [slice(a, b) for a, b in zip(np.cumsum([0, *sizes[:-1]]), np.cumsum(sizes), strict=True)]
        self._last: list = [None] * len(self._providers)
        self._joined = np.zeros(0)

    def __call__(self) -> np.ndarray:
        parts = [p() for p in self._providers]
        if any(a is not b for a, b in zip(parts, self._last, strict=True)):
            # one part: its own array (a flat view of it), so that the same values stay the same object
            joined = [np.asarray(p, dtype=float).reshape(-1) for p in parts]
            self._joined = joined[0] if len(joined) == 1 else np.concatenate(joined)
            self._last[:] = parts
        return self._joined

    def moved(self, used: np.ndarray | None, now: np.ndarray) -> bool:
        """Whether ``now`` asks for another round after one solved with ``used`` (None: no round yet)."""
        if now is used:
            return False
        if used is None:
            return True
        for part, settled in zip(self._slices, self._settled, strict=True):
            old, new = used[part], now[part]
            if not (settled(old, new) if settled is not None else np.array_equal(old, new)):
                return True
        return False


class ProblemView:
    """The NLP as the solver sees it: here exactly as built.

    A subclass (:class:`sephyr.stages.StagewiseView`) reorders and lifts it;
    every conversion between the two goes through these methods.
    """

    def __init__(self, nlp: NLP):
        self.nlp = nlp

    def problem(self) -> dict:
        return casadi_problem(self.nlp)

    def inputs(self, bounds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """x0, lbx, ubx, lbg, ubg in the solver's order, from the NLP's."""
        return bounds

    def nlp_x(self, z: np.ndarray) -> np.ndarray:
        """The NLP's primal vector from the solver's."""
        return z

    def nlp_g(self, gz: np.ndarray) -> np.ndarray:
        """The NLP's constraint values from the solver's."""
        return gz


class IterationCallback(ca.Callback):
    def __init__(self, nx: int, ng: int, np_: int, hooks, after: Callable[[], None], to_nlp=None, bounds=None):
        ca.Callback.__init__(self)
        self._dims = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1, "p": np_, "lam_p": np_}
        self._hooks = hooks
        self._after = after
        self._to_nlp = to_nlp or (lambda z: z)  # the solver's primal vector to the NLP's
        self._bounds = bounds  # () -> (lbg, ubg) in the solver's order: the infeasibility a watcher is shown
        #: called with {"iteration", "objective", "infeasibility"} after each iteration (BuiltSolver.watch)
        self.watch: Callable[[dict], None] | None = None
        self.count = 0  # iterations since the watcher was set (one planner solve, all its rounds)
        self.error: BaseException | None = None
        self.interrupted = False  # an interrupt arrived during the callback: raised again once the solver returns
        self.construct("sephyr_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = self._dims[ca.nlpsol_out(i)]
        return ca.Sparsity.dense(n, 1) if n != 1 or ca.nlpsol_out(i) != "f" else ca.Sparsity.scalar()

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        if self.interrupted:  # a signal arrived during the solve (deferred_signals): stop the solver now
            np.frombuffer(res[0], dtype=float)[0] = 1
            return 0
        x = self._to_nlp(np.frombuffer(arg[0], dtype=float).copy())  # CasADi's memory: valid during this call only
        status = 0
        try:
            for hook in self._hooks:
                hook(x)
            self._after()
            self.count += 1
            if self.watch is not None:
                self.watch(self._progress(arg))
        except Exception as exc:  # surfaced after the solve; stop the solver cleanly
            self.error = exc
            status = 1
        except KeyboardInterrupt:  # raised by a handler outside deferred_signals: through C++ it is a SystemError
            self.interrupted = True
            status = 1
        np.frombuffer(res[0], dtype=float)[0] = status
        return 0

    def _progress(self, arg) -> dict:
        g = np.frombuffer(arg[2], dtype=float)
        worst = 0.0
        if self._bounds is not None and g.size:
            lbg, ubg = self._bounds()
            worst = max(0.0, float(np.max(lbg - g)), float(np.max(g - ubg)))
        objective = float(np.frombuffer(arg[1], dtype=float)[0])
        return {"iteration": self.count - 1, "objective": objective, "infeasibility": worst}  # Ipopt counts from 0


class BufferedSolve:
    """One ``nlpsol`` of an NLP, solved as often as asked through a ``FunctionBuffer``.

    ``solve()`` copies the NLP's current initial guess, bounds, parameters
    and live values into the bound arrays, runs the solver and returns its
    outputs (copies, in the NLP's order) and this solve's statistics: the
    buffer's CasADi timers add up over its solves, so each solve reports the
    difference.  ``view`` is how the solver sees the NLP (default: as built);
    ``callback=False`` leaves the iteration hooks to the caller (a solver that
    never calls back, e.g. Fatrop).  ``solve(duals=...)`` starts from given
    multipliers (an active-set SQP's warm start).
    """

    def __init__(
        self,
        nlp: NLP,
        plugin: str,
        name: str,
        options: dict,
        *,
        view: ProblemView | None = None,
        callback: bool = True,
    ):
        self.nlp = nlp
        self.view = view or ProblemView(nlp)
        self.live = LiveValues(nlp) if nlp.live else None
        self.n_static = nlp.n_parameters
        self.iteration = None
        opts = dict(options)
        if nlp.live and not parameters_read_through_buffer():
            raise SolverError(
                f"this CasADi ({ca.__version__}) copies an nlpsol's parameters at the start of a solve, "
                "so the hyperplanes cannot be updated between iterations; "
                "sephyr needs CasADi >= 3.6, whose FunctionBuffer reads them in place"
            )
        problem = self.view.problem()
        if nlp.iteration_hooks and callback:
            self.iteration = IterationCallback(
                problem["x"].numel(),
                problem["g"].numel(),
                problem["p"].numel(),
                nlp.iteration_hooks,
                self._write_live_after_iteration,
                self.view.nlp_x,
                lambda: (self._in["lbg"], self._in["ubg"]),
            )
            opts["iteration_callback"] = self.iteration
        self.solver = ca.nlpsol(name, plugin, problem, opts)
        s = self.solver
        self._in = {s.name_in(i): np.zeros(s.size1_in(i) * s.size2_in(i)) for i in range(s.n_in())}
        self._out = {s.name_out(i): np.zeros(s.size1_out(i) * s.size2_out(i)) for i in range(s.n_out())}
        self._buffer, self._call = s.buffer()
        for i in range(s.n_in()):  # the buffer points into these arrays for its whole life
            self._buffer.set_arg(i, memoryview(self._in[s.name_in(i)]))
        for i in range(s.n_out()):
            self._buffer.set_res(i, memoryview(self._out[s.name_out(i)]))
        self._timers: dict[str, float] = {}
        self._live_written = self._live_at_start = None
        #: whether the hooks of the solver's last iteration callback moved the live values (see live_moved)
        self.moved_at_last_iteration = False

    def _interrupt(self) -> None:
        if self.iteration is not None:
            self.iteration.interrupted = True

    def _write_live(self) -> None:
        if self.live is not None:
            values = self.live()
            self._in["p"][self.n_static :] = values
            self._live_written = values  # providers hand back a new array only when the values change

    def _write_live_after_iteration(self) -> None:
        before = self._live_written
        self._write_live()
        self.moved_at_last_iteration = self.live.moved(before, self._live_written)

    def live_moved(self) -> bool:
        """Whether the live values moved since the last solve started (hooks the caller ran included) so that
        the solve's answer no longer serves (:meth:`LiveValues.moved`).

        A provider hands back a new array whenever its values change, and may hand back one that holds the same
        values (the engine's after a store that kept every plane): a new array is compared by value."""
        self._write_live()
        return self.live.moved(self._live_at_start, self._live_written)

    def solve(self, duals: dict[str, np.ndarray] | None = None) -> tuple[dict[str, np.ndarray], dict, float]:
        """(outputs, statistics of this solve, wall time); evaluation errors raise RuntimeError.

        ``duals``: ``lam_x0``/``lam_g0`` to start from, in the solver's order (a previous solve's raw
        ``lam_x``/``lam_g`` outputs); default zero.  ``x`` and ``g`` come back in the NLP's order.
        """
        nlp = self.nlp
        for name, value in self.view.inputs(nlp.bounds()).items():
            self._in[name][:] = value
        for name in ("lam_x0", "lam_g0"):
            value = 0.0 if duals is None else np.asarray(duals.get(name, ()), dtype=float)
            if duals is not None and value.shape != self._in[name].shape:
                raise ConfigError(
                    "warm_start.duals",
                    f"{name} of shape {value.shape}",
                    accepted=f"{self._in[name].size} values: a solve's multipliers on this planner (final_duals)",
                )
            self._in[name][:] = value
        self._in["p"][: self.n_static] = nlp.parameter_values()
        self._write_live()
        self._live_at_start = self._live_written
        self.moved_at_last_iteration = False
        if self.iteration is not None:
            self.iteration.error, self.iteration.interrupted = None, False
        t0 = time.perf_counter()
        try:
            with deferred_signals(self._interrupt):
                self._call()
            if self.iteration is not None and self.iteration.interrupted:
                raise KeyboardInterrupt
        finally:
            elapsed = time.perf_counter() - t0
            stats = self._buffer.stats()
            totals = {k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "t_proc_", "n_call_"))}
            stats.update({k: v - self._timers.get(k, 0.0) for k, v in totals.items()})  # this solve's share
            self._timers = totals
        out = {k: v.copy() for k, v in self._out.items()}
        out["x"], out["g"] = self.view.nlp_x(out["x"]), self.view.nlp_g(out["g"])
        return out, stats, elapsed


#: the signals a solve defers: Ctrl-C, and SIGTERM (which ``sephyr`` handles as Ctrl-C)
DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: the options of a solver plugin that runs in rounds (:func:`solve_in_rounds`), declared once for all of them
ROUND_TOLERANCE = Option(
    1e-6, "float", "rounds also stop when the solution moved by at most this (relative, ∞-norm)", positive
)
ACCEPTABLE_ROUND_TOLERANCE = Option(
    1e-4,
    "float",
    "when the rounds run out, the last one converged and its last three steps shrink, the solution still within "
    "this (relative, ∞-norm) of where the steps lead is Rounds_To_Acceptable_Level, a success (the certificate "
    "judges it as any plan); 0: Maximum_Rounds_Exceeded, a failure",
    non_negative,
)


@contextlib.contextmanager
def deferred_signals(on_signal: Callable[[], None]):
    """While CasADi runs a solve, SIGINT and SIGTERM are noted (``on_signal`` stops the solver at its next
    iteration callback) instead of handled: a handler's exception raised in Python code that CasADi calls
    comes out of the C++ call as a SystemError. Once the solve has returned, the signal's own handler runs.
    Signals are handled on the main thread only, so a solve on another thread defers nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def note(signum, frame) -> None:
        received.append(signum)
        on_signal()

    previous = {s: signal.signal(s, note) for s in DEFERRED_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if received:
            signum, handler = received[0], previous[received[0]]
            if callable(handler):
                handler(signum, None)  # Python's own SIGINT handler raises KeyboardInterrupt
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), signum)  # the default action: end the process, as without the deferral


@lru_cache(maxsize=1)
def parameters_read_through_buffer() -> bool:
    """Does an nlpsol called through a FunctionBuffer see parameter values written during its iteration callback?

    A probe, once per process (about 5 ms): min x² s.t. x ≥ p from x = 10, p
    moved from 1 to 5 at the third iteration; the answer is 5 only if the
    solver read the moved value.
    """
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    values = {
        "x0": 10.0,
        "p": 1.0,
        "lbx": -math.inf,
        "ubx": math.inf,
        "lbg": 0.0,
        "ubg": math.inf,
        "lam_x0": 0.0,
        "lam_g0": 0.0,
    }
    arrays = {k: np.array([v]) for k, v in values.items()}
    calls = []

    def move(_x) -> None:
        calls.append(1)
        if len(calls) == 3:
            arrays["p"][0] = 5.0

    probe = IterationCallback(1, 1, 1, [move], lambda: None)
    solver = ca.nlpsol(
        "sephyr_probe",
        "ipopt",
        {"x": x, "p": p, "f": x * x, "g": x - p},
        {
            "ipopt": {"print_level": 0, "sb": "yes"},
            "print_time": False,
            "iteration_callback": probe,
            "calc_lam_p": False,
        },
    )
    buffer, call = solver.buffer()
    outputs = {solver.name_out(i): np.zeros(1) for i in range(solver.n_out())}
    for i in range(solver.n_in()):
        buffer.set_arg(i, memoryview(arrays[solver.name_in(i)]))
    for i in range(solver.n_out()):
        buffer.set_res(i, memoryview(outputs[solver.name_out(i)]))
    call()
    return abs(outputs["x"][0] - 5.0) < 1e-4


@contextlib.contextmanager
def quiet_stdout():
    """File descriptor 1 to /dev/null for a while: for banners C++ libraries print as they load.

    ``sephyr check --json`` and ``sephyr solve`` write to stdout, which must stay theirs.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def pass_through(options: dict, key: str = "options") -> dict:
    """A solver plugin's table of options for CasADi, checked: each a finite number, a boolean or a string."""
    for name, value in options.items():
        if not isinstance(value, (bool, int, float, str)) or (isinstance(value, float) and not math.isfinite(value)):
            raise ConfigError(
                f"{key}.{name}", f"got {value!r}", accepted="a finite number, a boolean or a string (a solver option)"
            )
    return dict(options)


def first_line(exc: BaseException) -> str:
    """The line of a CasADi error that says what went wrong: an unknown option's, else the last."""
    text = [re.sub(r"^.*?\.[ch]pp:\d+: ", "", line) for line in str(exc).strip().splitlines() if line.strip()]
    unknown = [line for line in text if "Unknown option" in line]
    if unknown:
        return unknown[0] + " (CasADi's print_options() lists the accepted ones)"
    return text[-1] if text else type(exc).__name__


class NlpsolSolver(BuiltSolver):
    """A built ``nlpsol`` solver plugin: one :class:`BufferedSolve`, its outputs as a :class:`SolverOutput`.

    Subclasses say how to read their solver's statistics (:meth:`status_of`).
    With ``rounds > 1`` a solve is :func:`solve_in_rounds`: for solvers whose
    iterations do not see the hyperplanes move.
    """

    #: statuses explained in words in ``SolverOutput.reason``
    reasons: dict[str, str] = {}

    def __init__(
        self,
        nlp: NLP,
        plugin: str,
        options: dict,
        *,
        view: ProblemView | None = None,
        callback: bool = True,
        rounds: int = 1,
        round_tolerance: float = 1e-9,
        acceptable_round_tolerance: float = 0.0,
        warm_duals: bool = False,
        option_tables: Mapping[str, Mapping] | None = None,
        setup_key: tuple[str, str] = ("solver", "a solver that can take this NLP"),
    ):
        """``option_tables``: the config tables the options came from (key -> table), so that a rejected option
        is blamed on the table that holds it (default: all of them ``solver.options``); ``setup_key``: the key
        (and what it accepts) blamed when the set-up fails for another reason (a QP solver refusing the NLP's
        structure is no option of the user's)."""
        self.nlp = nlp
        self.rounds, self.round_tolerance, self.warm_duals = rounds, round_tolerance, warm_duals
        self.acceptable_round_tolerance = acceptable_round_tolerance
        self.callback = callback
        try:
            with quiet_stdout():  # a plugin library may print a banner as it loads (qpOASES does)
                self.buffered = BufferedSolve(nlp, plugin, f"sephyr_{plugin}", options, view=view, callback=callback)
        except RuntimeError as exc:
            tables = dict(option_tables or {"solver.options": options})
            unknown = re.search(r"Unknown option: (\S+)", str(exc))
            key = next((k for k, t in tables.items() if unknown and unknown.group(1) in t), None)
            if unknown is None:
                key, accepted = setup_key
            else:
                key, accepted = key or next(iter(tables)), f"valid {plugin} options"
            raise ConfigError(key, f"{plugin} rejected the set-up: {first_line(exc)}", accepted=accepted) from None

    @property
    def watch(self) -> Callable[[dict], None] | None:
        iteration = self.buffered.iteration
        return iteration.watch if iteration is not None else None

    @watch.setter
    def watch(self, fn: Callable[[dict], None] | None) -> None:
        if self.buffered.iteration is not None:  # a solver that never calls back (Fatrop) has nothing to watch
            self.buffered.iteration.watch = fn
            self.buffered.iteration.count = 0  # counted over the rounds of one planner solve

    def status_of(self, stats: dict) -> tuple[str, bool, int]:
        """(status, converged, iterations) from this solve's CasADi statistics."""
        return (
            str(stats.get("return_status", "unknown")),
            bool(stats.get("success", False)),
            int(stats.get("iter_count", 0)),
        )

    def solve(self, duals: dict | None = None) -> SolverOutput:
        """``duals``: the multipliers to start from (an earlier solve's :attr:`last_duals` on this NLP)."""
        if self.rounds > 1:
            return solve_in_rounds(self, duals)
        out, self.last_duals = self.solve_once(duals)
        return out

    def solve_once(self, duals: dict | None = None) -> tuple[SolverOutput, dict | None]:
        """One solver run from the NLP's current initial guess; (output, its raw multipliers for a warm start)."""
        nlp, iteration = self.nlp, self.buffered.iteration
        t0 = time.perf_counter()
        try:
            res, stats, elapsed = self.buffered.solve(duals)
        except RuntimeError as exc:  # evaluation errors: a result, not a crash
            failed = SolverOutput(
                nlp.bounds()["x0"],
                math.nan,
                np.full(nlp.n_constraints, np.nan),
                False,
                "exception",
                0,
                time.perf_counter() - t0,
                first_line(exc),
            )
            return failed, None
        status, success, iterations = self.status_of(stats)
        reason = ""
        if iteration is not None and iteration.error is not None:
            failed_plugin = isinstance(iteration.error, PluginFailure)
            status = "plugin_error" if failed_plugin else "iteration_hook_failed"
            reason = str(iteration.error) if failed_plugin else f"{type(iteration.error).__name__}: {iteration.error}"
            success = False
        elif not success:
            reason = self.reasons.get(status, status.replace("_", " ").lower())
        out = SolverOutput(
            x=res["x"],
            objective=float(res["f"][0]),
            g=res["g"],
            success=success,
            status=status,
            iterations=iterations,
            wall_time_s=elapsed,
            reason=reason,
            stats={
                "t_wall_nlp_f": _t(stats, "nlp_f"),
                "t_wall_nlp_g": _t(stats, "nlp_g"),
                "t_wall_nlp_jac_g": _t(stats, "nlp_jac_g"),
                "t_wall_nlp_hess_l": _t(stats, "nlp_hess_l"),
                "t_wall_callback": _t(stats, "callback_fun"),  # the iteration callback: hyperplane updates included
            },
        )
        return out, {"lam_x0": res["lam_x"], "lam_g0": res["lam_g"]}


def _t(stats: dict, name: str) -> float:
    return float(stats.get(f"t_wall_{name}", 0.0) or 0.0)


def solve_in_rounds(solver: NlpsolSolver, duals: dict | None = None) -> SolverOutput:
    """Solve until the hyperplanes stop moving: Algorithm 1 with updates between solves, not only iterations.

    A round solves the NLP from the last round's solution with the
    hyperplanes as they stand.  After it, the NLP's iteration hooks run at
    its solution (unless the solver already called them after its last
    iteration).  The rounds stop when a round converged and left the
    hyperplanes where it found them (for a solver that calls back: where they
    were when it judged its last iterate, i.e. its last callback did not move
    them; planes moved earlier in the round are those it converged with), or
    converged with a solution that moved by at most ``round_tolerance``
    (relative, infinity norm) from the previous round's, so that planes which
    still flicker cannot change it.  A round that failed is solved again from
    where it ended (with its multipliers, under ``warm_duals``; measured:
    sqpmethod's ``Search_Direction_Becomes_Too_Small`` two to six rounds in a
    row on the moving example's re-plans, then converged).  Else, after
    ``rounds`` rounds, status ``Maximum_Rounds_Exceeded``, unless the rounds are
    settling: the last four converged and the solution is within
    ``acceptable_round_tolerance`` (relative) of where its shrinking steps lead
    (:func:`settling_distance`), status ``Rounds_To_Acceptable_Level``, a
    success as Ipopt's ``Solved_To_Acceptable_Level`` is.  Iterations and
    wall time add up over the rounds; ``stats["rounds"]`` counts them.
    ``duals``: the first round's multipliers (default zero); the solver's
    ``last_duals`` are the last round's.
    """
    nlp, buffered = solver.nlp, solver.buffered
    guess = nlp.bounds()["x0"]
    outputs: list[SolverOutput] = []
    t_hooks = 0.0
    try:
        for _ in range(solver.rounds):
            out, raw = solver.solve_once(duals)
            solver.last_duals = raw
            outputs.append(out)
            if out.status in ("exception", "plugin_error", "iteration_hook_failed") or not nlp.live:
                break
            t0 = time.perf_counter()
            if not solver.callback or buffered.iteration is None:
                failed = nlp.run_iteration_hooks(out)
                if failed is not None:
                    outputs[-1] = failed
                    break
                moved = buffered.live_moved()
            else:
                # the solver judged its last iterate before that iteration's hooks ran (sqpmethod checks
                # convergence after its callback, on values computed before it): only hooks that moved the
                # planes there leave the round's answer stale; planes moved earlier in the round it has seen
                moved = buffered.moved_at_last_iteration
            t_hooks += time.perf_counter() - t0
            if not moved and out.success:
                break
            if len(outputs) > 1 and out.success:
                step = np.abs(out.x - outputs[-2].x).max(initial=0.0)
                if step <= solver.round_tolerance * (1.0 + np.abs(out.x).max(initial=0.0)):
                    break
            nlp.set_initial_vector(out.x)
            duals = raw if solver.warm_duals else None
        else:
            last = outputs[-1]
            left = settling_distance(outputs)
            if left <= solver.acceptable_round_tolerance * (1.0 + np.abs(last.x).max(initial=0.0)):
                outputs[-1] = dataclasses.replace(
                    last,
                    status="Rounds_To_Acceptable_Level",
                    reason=f"the hyperplanes still moved after {solver.rounds} rounds, the solution within about "
                    f"{left:.2g} of where its shrinking steps lead",
                )
            else:
                outputs[-1] = dataclasses.replace(
                    last,
                    success=False,
                    status="Maximum_Rounds_Exceeded",
                    reason=f"the hyperplanes still moved after {solver.rounds} rounds (last round: {last.status})",
                )
    finally:
        nlp.set_initial_vector(guess)  # the NLP's initial guess stays the caller's
    last = outputs[-1]
    stats = dict(last.stats)
    stats["rounds"] = len(outputs)
    stats["round_statuses"] = [o.status for o in outputs]
    stats["t_wall_between_rounds"] = t_hooks
    return dataclasses.replace(
        last,
        iterations=sum(o.iterations for o in outputs),
        wall_time_s=sum(o.wall_time_s for o in outputs) + t_hooks,
        stats=stats,
    )


def settling_distance(outputs: list[SolverOutput]) -> float:
    """How far the last round's solution may still be from where the rounds lead, or ``inf``.

    From the last four rounds, all converged: steps ``s1, s2, s3`` (∞-norm of
    consecutive solutions) that shrink, by ratios at most ``q < 1``.  Were the
    rounds to go on contracting by ``q``, the steps left would add up to
    ``s3 (q + q² + …) = s3 q / (1 − q)``.  An estimate of optimality, not of
    safety: a plan is judged by the certificate whatever its status.  Measured
    (nose-first parallel parking with Fatrop, seed 3): rounds contracting by
    about 0.55 each, 2e-4 m from their end when the 20 rounds ran out.
    """
    last = outputs[-4:]
    if len(last) < 4 or not all(o.success for o in last):
        return math.inf
    steps = [float(np.abs(b.x - a.x).max(initial=0.0)) for a, b in itertools.pairwise(last)]
    if steps[0] <= 0.0 or steps[1] <= 0.0:  # a zero step ends the rounds before (round_tolerance)
        return math.inf
    q = max(steps[1] / steps[0], steps[2] / steps[1])
    return steps[2] * q / (1.0 - q) if q < 1.0 else math.inf
