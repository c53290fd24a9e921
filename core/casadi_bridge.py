"""CasADi plumbing shared by every ``nlpsol``-based solver plugin.

* :class:`LiveValues` — one Python ``Callback`` that returns the current value
  of every live parameter.  Its Jacobian is declared *structurally zero*
  (``has_jac_sparsity``/``get_jac_sparsity``, not just ``get_jacobian``):
  otherwise CasADi assumes a dense Jacobian and the constraint Jacobian and
  Hessian fill in (measured: 9.2 ms vs 0.96 ms per Ipopt iteration).
* :class:`IterationCallback` — ``nlpsol``'s ``iteration_callback``: runs the
  NLP's iteration hooks with the current primal iterate.

Both use ``eval_buffer`` (raw memory in and out) instead of ``eval``: with
``eval``, SWIG wraps every input in a ``DM`` first, and for the iteration
callback's seven inputs that alone cost 85 µs per iteration against 16 µs
(measured, holonomic example, N = 30).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .nlp import NLP


class LiveValues(ca.Callback):
    def __init__(self, n_in: int, providers, sizes: list[int]):
        ca.Callback.__init__(self)
        self._n_in = n_in
        self._value = _joined(providers)
        self._n_out = int(sum(sizes))
        self.evaluations = 0  # Python crossings from function evaluations, and their time: per-iteration diagnostics
        self.seconds = 0.0
        self.construct("sephyr_live_values", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._n_in, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self._n_out, 1)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        t0 = time.perf_counter()
        np.frombuffer(res[0], dtype=float)[:] = self._value()
        self.evaluations += 1
        self.seconds += time.perf_counter() - t0
        return 0

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return ca.Sparsity(self._n_out, self._n_in)

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        x = ca.MX.sym("x", self._n_in)
        out = ca.MX.sym("out", self._n_out)
        return ca.Function(name, [x, out], [ca.MX(self._n_out, self._n_in)], inames, onames, opts)


def _joined(providers):
    """One flat value for all live parameters: their values joined, again only when one changes.

    Providers hand back the very same array until its values change (the
    contract of :meth:`sephyr.nlp.NLP.live_parameter`).
    """
    if len(providers) == 1:  # the common case (one hyperplane vector): no joining at all
        (provider,) = providers
        return lambda: np.asarray(provider(), dtype=float).reshape(-1)
    last: list = [None] * len(providers)
    joined = np.zeros(0)

    def value() -> np.ndarray:
        nonlocal joined
        parts = [p() for p in providers]
        if any(a is not b for a, b in zip(parts, last)):
            joined = np.concatenate([np.asarray(p, dtype=float).reshape(-1) for p in parts])
            last[:] = parts
        return joined

    return value


class IterationCallback(ca.Callback):
    def __init__(self, nx: int, ng: int, np_: int, hooks):
        ca.Callback.__init__(self)
        self._dims = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1, "p": np_, "lam_p": np_}
        self._hooks = hooks
        self.error: BaseException | None = None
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
        x = np.frombuffer(arg[0], dtype=float).copy()  # CasADi's memory: valid during this call only
        status = 0
        try:
            for hook in self._hooks:
                hook(x)
        except Exception as exc:  # surfaced after the solve; stop the solver cleanly
            self.error = exc
            status = 1
        np.frombuffer(res[0], dtype=float)[0] = status
        return 0


def casadi_problem(nlp: NLP) -> tuple[dict, list, dict]:
    """The ``nlpsol`` problem dict (``p``: the NLP's parameters), objects that must outlive the solver, and solver options.

    With live parameters, the constraint Jacobian and the Lagrangian's
    Hessian are generated in SX with the live values as one more input and
    handed to ``nlpsol`` (options ``jac_g``, ``hess_lag``), wrapped around a
    single call of the live-value callback.  Left to itself, CasADi
    differentiates through the MX call of the constraint function instead,
    which cost 4-5x more per evaluation on the UR5 (jac_g 0.53 vs 0.11 ms,
    hess_l 0.74 vs 0.11 ms per iteration) for the same numbers.
    """
    x, p = nlp.x, nlp.p
    if not nlp.live:
        return {"x": x, "p": p, "f": nlp.objective, "g": nlp.g}, [], {}
    live_p = ca.vertcat(*[lp.symbol for lp in nlp.live])
    if ca.depends_on(nlp.objective, live_p):
        raise ValueError("live parameters may enter the constraints only, not the objective")
    g = nlp.g
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    # separate functions so that evaluating f never calls back into Python
    objective = ca.Function("sephyr_f", [x, p], [nlp.objective])
    constraints = ca.Function("sephyr_g", [x, p, live_p], [g])
    jacobian = ca.Function("sephyr_jac_g", [x, p, live_p], [g, ca.jacobian(g, x)])
    hessian = ca.Function("sephyr_hess_l", [x, p, live_p, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * nlp.objective + ca.dot(lam_g, g), x)[0])])
    xm, pm = ca.MX.sym("x", x.numel()), ca.MX.sym("p", p.numel())
    lam_fm, lam_gm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    live = LiveValues(x.numel(), [lp.value for lp in nlp.live], [lp.symbol.numel() for lp in nlp.live])
    values = live(xm)
    options = {
        "jac_g": ca.Function("nlp_jac_g", [xm, pm], jacobian(xm, pm, values), ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [xm, pm, lam_fm, lam_gm], [hessian(xm, pm, values, lam_fm, lam_gm)], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }
    problem = {"x": xm, "p": pm, "f": objective(xm, pm), "g": constraints(xm, pm, values)}
    return problem, [live, objective, constraints, jacobian, hessian, *options.values()], options
