"""A fixed number of hyperplane rows per robot primitive and slot, whatever the number of obstacles.

A decoupled row ``w·p + b ≥ D`` never names its obstacle: the obstacle is
only the data of its plane.  So the NLP can hold ``B`` planes per slot and
robot primitive instead of one per obstacle, and its size, its build and the
solver's factorisation no longer grow with the map.  The engine still keeps
a plane for every pair; at every update :class:`PlaneBudget` hands the ``B``
rows of each (slot, primitive) to the obstacles whose planes bind most: the
least slack ``w·p + b − D`` at the current iterate (a plane's slack never
exceeds its pair's distance, so the nearest obstacles come first, and a far
pair whose stale plane still binds keeps its row, as it would keep its row in
the all-rows NLP).  A row keeps its obstacle until an obstacle within the
filters' reach with less slack needs it (:meth:`PlaneBudget.assign`).

What it keeps:

* An obstacle without a row is unconstrained until it gets one.  Wherever
  every pair without a row has a positive slack at the solution, the solution
  is one of the all-rows NLP (its constraints there are inactive): recorded
  as ``budget_unassigned_slack`` (the least such slack, NaN with no pair left
  out; on grids with neighbour lists a lower bound on it where no pair left
  out is within the lists' reach).
* When more than ``B`` obstacles of a (slot, primitive) lie within the
  filters' reach (``broad_phase_ls``, ``broad_phase_qp``) at an update, the
  farther ones wait for a row: counted in ``budget_overflows``, the most at
  once in ``budget_most_within_reach``; the decoupled formulation solves a
  failed solve once more with that many rows (``budget_overflow = "grow"``).
* Success is decided as always by exact distances to every obstacle
  (:mod:`sephyr.certify`), never by the rows.
"""

from __future__ import annotations

import numpy as np

from .engine import HyperplaneEngine, same_vertices


def plane_budget_value(value) -> str | None:
    """The check of a formulation's ``plane_budget`` option: None when accepted, else what is."""
    ok = value == "all" or (isinstance(value, int) and not isinstance(value, bool) and value >= 1)
    return None if ok else plane_budget_value.accepted


plane_budget_value.accepted = "'all' or a whole number >= 1"


class PlaneBudget:
    """Which obstacle each of the ``per_primitive`` plane rows of every (slot, robot primitive) stands for."""

    def __init__(self, engine: HyperplaneEngine, per_primitive: int):
        K, Nr, No = engine.shape
        if not 1 <= per_primitive < No:
            raise ValueError(f"a budget of {per_primitive} planes for {No} obstacles")
        self.engine = engine
        self.per_primitive = per_primitive
        #: (K, Nr, B): the obstacle of each row
        self.assigned = np.broadcast_to(np.arange(per_primitive), (K, Nr, per_primitive)).copy()
        self._values: np.ndarray | None = None
        self._assigned_once = False
        slot, primitive = np.indices((K, Nr))
        self._cells = (slot[:, :, None], primitive[:, :, None])  # with ``assigned``: fancy indices of the rows
        self._row_cells = tuple(np.repeat(a.reshape(-1), per_primitive) for a in (slot, primitive))  # flat, row-major
        self._assigned_at: tuple[np.ndarray, int] | None = None  # the vertices and plane writes of the last assign

    def reset(self) -> None:
        """Forget the last scene's rows: the next :meth:`assign` hands them out afresh, so a planner reused for a
        new scene (a study's cache, a closed loop) solves it as a planner built for it does."""
        self.assigned = np.broadcast_to(np.arange(self.per_primitive), self.assigned.shape).copy()
        self._assigned_once = False
        self._assigned_at = None
        self._values = None

    def values(self) -> np.ndarray:
        """Live-parameter vector of the rows' planes: every normal (row-major), then every offset."""
        if self._values is None:
            k, j = self._cells
            w = self.engine.w[k, j, self.assigned]
            offset = self.engine.offset[k, j, self.assigned]
            self._values = np.concatenate([w.reshape(-1), offset.reshape(-1)])
        return self._values

    def assign(self, sample_vertices: np.ndarray) -> None:
        """Hand rows to obstacles at these robot vertices (K samples, Nr, v, d).

        The first time, each (slot, primitive) takes the ``B`` obstacles of
        least slack.  Afterwards a row changes hands only for an obstacle
        within the filters' reach that has none, and only from the obstacle of
        largest slack that has one, if that slack is larger: the solver's row
        (its slack variable and multiplier) stays with its obstacle while
        nothing nearer needs it (handing rows around among far obstacles
        doubled Ipopt's iterations on the UR5).

        At the last assignment's vertices, with no plane stored since, the
        rows stay as they are (the rule would hand none over) and nothing is
        counted again.
        """
        engine = self.engine
        last = self._assigned_at
        if last is not None and last[1] == engine.plane_writes and same_vertices(last[0], sample_vertices):
            return
        self._assigned_at = (sample_vertices.copy(), engine.plane_writes)
        B = self.per_primitive
        vertices = engine.slots.vertices(sample_vertices)
        slack = engine.slack(vertices)  # (K, Nr, No): exact wherever it may be within reach
        cells = self._cells  # fancy indices: put_along_axis costs 5x
        if not engine.slack_is_exact:  # the rows' own exactly: a row leaves the one of most slack
            held = (*self._row_cells, self.assigned.reshape(-1))
            slack[held] = engine.slack_of(held, vertices)
        reach = max(engine.filters.broad_phase_ls, engine.filters.broad_phase_qp)
        holds = np.zeros(slack.shape, dtype=bool)
        holds[(*cells, self.assigned)] = True
        if not self._assigned_once:
            self.assigned = np.argpartition(slack, B - 1, axis=2)[:, :, :B]
            self._assigned_once = True
            engine.stats.budget_reassigned += int((~holds[(*cells, self.assigned)]).sum())
        else:
            waiting = (slack <= reach) & ~holds
            for k, j in zip(*np.nonzero(waiting.any(axis=2)), strict=True):
                rows, own = self.assigned[k, j], slack[k, j]
                for newcomer in np.nonzero(waiting[k, j])[0][np.argsort(own[waiting[k, j]])]:
                    worst = int(np.argmax(own[rows]))
                    if own[rows[worst]] <= own[newcomer]:
                        break
                    rows[worst] = newcomer
                    engine.stats.budget_reassigned += 1
        most = int((slack <= reach).sum(axis=2).max())
        engine.stats.budget_overflows += int(most > B)
        engine.stats.budget_most_within_reach = max(engine.stats.budget_most_within_reach, most)
        left_out = np.ones(slack.shape, dtype=bool)
        left_out[(*cells, self.assigned)] = False
        engine.stats.budget_unassigned_slack = float(slack[left_out].min())
        self._values = None
