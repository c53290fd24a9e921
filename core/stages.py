"""The NLP stage by stage, for structure-exploiting OCP solvers (Fatrop).

Fatrop solves ``min Σ l_k(x_k, u_k)`` subject to ``x_{k+1} = f_k(x_k, u_k)``
and stage constraints ``g_k(x_k, u_k)``, and needs the NLP in exactly that
order: variables ``x_0, u_0, x_1, u_1, …, x_N, u_N``, constraints per stage
``k < N`` first the gap-closing rows of ``x_{k+1}`` (with an identity on
``x_{k+1}``), then the stage's own rows.

A transcription describes its NLP with a :class:`~sephyr.nlp.StageLayout` (which
variables are the states and controls of each stage, which rows close each
gap, which variables are *global*, e.g. a free final time).
:class:`StagewiseView` derives the rest from the constraint Jacobian's
sparsity and builds the stage-wise problem, as rockit does for its Fatrop
method:

* a formulation's variables (the coupled hyperplanes) become extra controls
  of the one stage whose rows they appear in, or, when they appear in the
  rows of stages k and k + 1 (a swept plane), controls of stage k carried
  to stage k + 1 as states (a copy, gap ``w_{k+1} = w_k``);
* every other row (start, goal, collision, hyperplane norms) becomes a row of
  the one stage whose variables it uses;
* a global variable becomes one more state, with a copy per stage and gaps
  ``T_{k+1} = T_k`` (rockit lifts a free time the same way).

A row or variable that ties stages farther apart makes the NLP not
stage-wise: :class:`~sephyr.errors.SolverError`, naming it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .casadi_bridge import ProblemView, casadi_problem
from .errors import SolverError
from .nlp import NLP, StageLayout


class StagewiseView(ProblemView):
    """The NLP reordered and lifted stage by stage (see the module docstring)."""

    def __init__(self, nlp: NLP, layout: StageLayout):
        super().__init__(nlp)
        self.layout = layout
        n_x, N = nlp.n_variables, layout.N
        anchor = np.full(n_x, -1)  # the stage of each state and control
        for k, idx in enumerate(layout.states):
            anchor[idx] = k
        for k, idx in enumerate(layout.controls):
            anchor[idx] = k
        is_global = np.zeros(n_x, dtype=bool)
        is_global[layout.globals] = True
        problem = casadi_problem(nlp)
        x, g = problem["x"], problem["g"]
        n_g = g.numel()
        jac = ca.jacobian_sparsity(g, x) if n_g else ca.Sparsity(0, n_x)
        rows, cols = (np.asarray(a, dtype=int) for a in jac.get_triplet())
        local = ~is_global[cols]
        rows, cols = rows[local], cols[local]
        gap_rows = np.concatenate(layout.gaps) if layout.gaps else np.zeros(0, dtype=int)
        path = np.setdiff1d(np.arange(n_g), gap_rows)
        # a row's anchor: the one stage whose states and controls it uses (-1: none)
        anchored = anchor[cols] >= 0
        row_stage = np.full(n_g, -1)
        np.maximum.at(row_stage, rows[anchored], anchor[cols[anchored]])
        low = np.full(n_g, N + 1)
        np.minimum.at(low, rows[anchored], anchor[cols[anchored]])
        mixed = path[(row_stage[path] >= 0) & (low[path] != row_stage[path])]
        if mixed.size:
            r = int(mixed[0])
            raise SolverError(
                f"constraint row {r} ({_block_of(nlp.constraint_blocks, r)}) ties stages {low[r]} and "
                f"{row_stage[r]}: the NLP is not stage-wise"
            )
        # a formulation's own variables: at home in the stage of the anchored rows they appear in, or carried
        # from stage k to k + 1 when they appear in both (a swept coupled plane constrains both ends)
        home, carried = anchor.copy(), np.zeros(n_x, dtype=bool)
        for v in np.nonzero((anchor < 0) & ~is_global)[0]:
            stages = sorted({int(s) for s in row_stage[rows[cols == v]] if s >= 0})
            if len(stages) == 2 and stages[1] == stages[0] + 1:
                carried[v] = True
            elif len(stages) != 1:
                raise SolverError(
                    f"variable {v} ({_block_of(nlp.variable_blocks, v)}) appears at stages {stages or 'none'}: "
                    "the NLP is not stage-wise"
                )
            home[v] = stages[0]
        # a row without an anchor (an obstacle's side of a coupled plane, a norm) belongs to its variables' home
        unanchored = path[row_stage[path] < 0]
        lowest_home = np.full(n_g, N + 1)
        np.minimum.at(lowest_home, rows, home[cols])
        row_stage[unanchored] = np.where(lowest_home[unanchored] <= N, lowest_home[unanchored], 0)
        in_path = np.isin(rows, path) & ~anchored
        fits = (home[cols] == row_stage[rows]) | (carried[cols] & (home[cols] + 1 == row_stage[rows]))
        if not fits[in_path].all():
            r = int(rows[in_path][~fits[in_path]][0])
            raise SolverError(
                f"constraint row {r} ({_block_of(nlp.constraint_blocks, r)}) uses variables of stages other than "
                f"its stage {row_stage[r]}: the NLP is not stage-wise"
            )
        declared = anchor >= 0
        extras = [np.nonzero((home == k) & ~declared & ~carried)[0] for k in range(N + 1)]
        carry_out = [np.nonzero((home == k) & carried)[0] for k in range(N + 1)]  # controls of k, states of k + 1
        carry_in = [np.zeros(0, dtype=int), *carry_out[:-1]]
        controls = [
            np.concatenate([layout.controls[k] if k < N else np.zeros(0, int), extras[k], carry_out[k]])
            for k in range(N + 1)
        ]
        # stage k's variables: state [x_k, global copies, carried copies], then control [u_k, extras, carried]
        states = [np.concatenate([layout.states[k], layout.globals, carry_in[k]]).astype(int) for k in range(N + 1)]
        state_syms = [ca.SX.sym(f"x{k}", len(states[k])) for k in range(N + 1)]
        control_syms = [ca.SX.sym(f"u{k}", len(controls[k])) for k in range(N + 1)]
        base = [None] * n_x
        for k in range(N + 1):
            for i, v in enumerate(layout.states[k]):
                base[v] = state_syms[k][i]
            for i, v in enumerate(controls[k]):
                base[v] = control_syms[k][i]
        self._order = np.concatenate([np.concatenate([states[k], controls[k]]) for k in range(N + 1)]).astype(int)

        def at_stage(k: int) -> ca.SX:
            """The NLP's variables as stage k's rows see them: globals and carried ones by stage k's copies."""
            entries = list(base)
            for i, v in enumerate(states[k][len(layout.states[k]) :], start=len(layout.states[k])):
                entries[v] = state_syms[k][i]
            return ca.vertcat(*entries)

        z_parts, g_parts, row_order = [], [], []
        for k in range(N + 1):
            z_parts += [state_syms[k], control_syms[k]]
            xk = at_stage(k)
            if k < N:  # the gap: x_{k+1} by the dynamics, the copies by their previous value
                g_parts.append(ca.substitute(g[layout.gaps[k].tolist()], x, xk))
                copies = state_syms[k + 1][len(layout.states[k + 1]) :]
                g_parts.append(copies - ca.vertcat(*[xk[int(v)] for v in states[k + 1][len(layout.states[k + 1]) :]]))
                row_order += [*layout.gaps[k].tolist(), *[-1] * copies.numel()]
            own = path[row_stage[path] == k]
            if own.size:
                g_parts.append(ca.substitute(g[own.tolist()], x, xk))
                row_order += own.tolist()
        self._row_order = np.asarray(row_order, dtype=int)
        self._problem = {
            "x": ca.vertcat(*z_parts),
            "p": problem["p"],
            "f": ca.substitute(problem["f"], x, at_stage(0)),
            "g": ca.vertcat(*g_parts),
        }
        self._first_copy = np.array([np.nonzero(self._order == v)[0][0] for v in range(n_x)])
        self.nx = [len(states[k]) for k in range(N + 1)]
        self.nu = [len(controls[k]) for k in range(N + 1)]
        self.ng = [int((row_stage[path] == k).sum()) for k in range(N + 1)]

    def problem(self) -> dict:
        return self._problem

    def inputs(self, bounds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        real = self._row_order >= 0
        rows = np.where(real, self._row_order, 0)
        out = {name: bounds[name][self._order] for name in ("x0", "lbx", "ubx")}
        for name in ("lbg", "ubg"):
            out[name] = np.where(real, bounds[name][rows], 0.0)  # the lifted gaps T_{k+1} − T_k = 0
        return out

    def nlp_x(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z)[self._first_copy]

    def nlp_g(self, gz: np.ndarray) -> np.ndarray:
        real = self._row_order >= 0
        out = np.empty(self.nlp.n_constraints)
        out[self._row_order[real]] = np.asarray(gz)[real]
        return out


def _block_of(blocks: dict, index: int) -> str:
    for name, block in blocks.items():
        if block.start <= index < block.start + block.size:
            return f"block {name!r}"
    return "no block"
