"""The NLP stage by stage, for structure-exploiting OCP solvers (Fatrop).

Fatrop solves ``min Σ l_k(x_k, u_k)`` subject to ``x_{k+1} = f_k(x_k, u_k)``
and stage constraints ``g_k(x_k, u_k)``, and needs the NLP in exactly that
order: variables ``x_0, u_0, x_1, u_1, …, x_N, u_N``, constraints per stage
``k < N`` first the gap-closing rows of ``x_{k+1}`` (with an identity on
``x_{k+1}``), then the stage's own rows.

A transcription describes its NLP with a :class:`StageLayout` (which
variables are the states and controls of each stage, which rows close each
gap, which variables are *global*, e.g. a free final time).
:class:`StagewiseView` derives the rest from the constraint Jacobian's
sparsity and builds the stage-wise problem, as rockit does for its Fatrop
method:

* a formulation's variables (the coupled hyperplanes) become extra controls
  of the one stage whose rows they appear in;
* every other row (start, goal, collision, hyperplane norms) becomes a row of
  the one stage whose variables it uses;
* a global variable becomes one more state, with a copy per stage and gaps
  ``T_{k+1} = T_k`` (rockit lifts a free time the same way).

A row or variable that ties two stages other than through a gap makes the NLP
not stage-wise: :class:`~sephyr.errors.SolverError`, naming it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .casadi_bridge import ProblemView, casadi_problem
from .errors import SolverError
from .nlp import NLP


@dataclass
class StageLayout:
    """What a transcription knows of its stages (indices into the NLP's variables and constraints)."""

    N: int
    states: list[np.ndarray]  # N + 1 index arrays: x_k
    controls: list[np.ndarray]  # N index arrays: u_k
    gaps: list[np.ndarray]  # N row arrays: x_{k+1} − F(x_k, u_k), row i for states[k + 1][i]
    globals: np.ndarray  # variables constant over the horizon (free final time): lifted to states


class StagewiseView(ProblemView):
    """The NLP reordered and lifted stage by stage (see the module docstring)."""

    def __init__(self, nlp: NLP, layout: StageLayout):
        super().__init__(nlp)
        self.layout = layout
        n_x, N = nlp.n_variables, layout.N
        stage = np.full(n_x, -1)
        for k, idx in enumerate(layout.states):
            stage[idx] = k
        for k, idx in enumerate(layout.controls):
            stage[idx] = k
        is_global = np.zeros(n_x, dtype=bool)
        is_global[layout.globals] = True
        gap_rows = np.concatenate(layout.gaps) if layout.gaps else np.zeros(0, dtype=int)
        problem = casadi_problem(nlp)
        x, g = problem["x"], problem["g"]
        jac = ca.jacobian_sparsity(g, x) if g.numel() else ca.Sparsity(0, n_x)
        rows, cols = (np.asarray(a, dtype=int) for a in jac.get_triplet())
        local = ~is_global[cols]
        rows, cols = rows[local], cols[local]
        # a formulation's variables belong to the stage of the state-bearing rows they appear in
        row_stage = np.full(g.numel(), -1)
        known = stage[cols] >= 0
        np.maximum.at(row_stage, rows[known], stage[cols[known]])
        free = np.nonzero((stage < 0) & ~is_global)[0]
        for v in free:
            stages = {int(s) for s in row_stage[rows[cols == v]] if s >= 0}
            if len(stages) != 1:
                raise SolverError(
                    f"variable {v} ({_block_of(nlp.variable_blocks, v)}) appears at stages {sorted(stages) or 'none'}: "
                    "the NLP is not stage-wise"
                )
            stage[v] = stages.pop()
        row_stage[:] = -1
        np.maximum.at(row_stage, rows, stage[cols])
        low = np.full(g.numel(), N + 1)
        np.minimum.at(low, rows, stage[cols])
        path = np.setdiff1d(np.arange(g.numel()), gap_rows)
        mixed = path[(row_stage[path] != low[path]) & (row_stage[path] >= 0)]
        if mixed.size:
            r = int(mixed[0])
            raise SolverError(
                f"constraint row {r} ({_block_of(nlp.constraint_blocks, r)}) ties stages {low[r]} and {row_stage[r]}: "
                "the NLP is not stage-wise"
            )
        row_stage[path[row_stage[path] < 0]] = 0  # rows of parameters only (none in sephyr's NLPs): stage 0
        n_glob = len(layout.globals)
        declared = np.zeros(n_x, dtype=bool)
        declared[np.concatenate([*layout.states, *layout.controls])] = True
        extras = [np.nonzero((stage == k) & ~declared)[0] for k in range(N + 1)]
        # the stage-wise variables: per stage [x_k, global copy k] then [u_k, extras_k]
        state_syms = [ca.SX.sym(f"x{k}", len(layout.states[k]) + n_glob) for k in range(N + 1)]
        control_syms = [
            ca.SX.sym(f"u{k}", (len(layout.controls[k]) if k < N else 0) + len(extras[k])) for k in range(N + 1)
        ]
        self._order = []  # per z entry: the NLP variable it is (global copies: the global)
        base = [None] * n_x
        for k in range(N + 1):
            controls = np.concatenate([layout.controls[k], extras[k]]) if k < N else extras[k]
            for i, v in enumerate(layout.states[k]):
                base[v] = state_syms[k][i]
            for i, v in enumerate(controls):
                base[v] = control_syms[k][i]
            self._order += [*layout.states[k].tolist(), *layout.globals.tolist(), *controls.tolist()]
        self._order = np.asarray(self._order, dtype=int)

        def at_stage(k: int) -> ca.SX:
            entries = list(base)
            for i, v in enumerate(layout.globals):
                entries[v] = state_syms[k][len(layout.states[k]) + i]
            return ca.vertcat(*entries)

        z_parts, g_parts, self._row_order, self._global_rows = [], [], [], []
        n_rows = 0
        for k in range(N + 1):
            z_parts += [state_syms[k], control_syms[k]]
            xk = at_stage(k)
            if k < N:
                rows_k = layout.gaps[k]
                g_parts.append(ca.substitute(g[rows_k.tolist()], x, xk))
                self._row_order += rows_k.tolist()
                n_rows += len(rows_k)
                if n_glob:
                    nxt = state_syms[k + 1][len(layout.states[k + 1]) :]
                    g_parts.append(nxt - state_syms[k][len(layout.states[k]) :])
                    self._global_rows += list(range(n_rows, n_rows + n_glob))
                    self._row_order += [-1] * n_glob
                    n_rows += n_glob
            own = path[row_stage[path] == k]
            if own.size:
                g_parts.append(ca.substitute(g[own.tolist()], x, xk))
                self._row_order += own.tolist()
                n_rows += own.size
        self._row_order = np.asarray(self._row_order, dtype=int)
        self._problem = {
            "x": ca.vertcat(*z_parts),
            "p": problem["p"],
            "f": ca.substitute(problem["f"], x, at_stage(0)),
            "g": ca.vertcat(*g_parts),
        }
        self._first_copy = np.array([np.nonzero(self._order == v)[0][0] for v in range(n_x)])
        self.nx = [len(layout.states[k]) + n_glob for k in range(N + 1)]
        self.nu = [int(control_syms[k].numel()) for k in range(N + 1)]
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
