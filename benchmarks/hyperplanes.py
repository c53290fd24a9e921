"""Hyperplane and per-iteration timings (issue targets; run: python benchmarks/hyperplanes.py).

Prints:
* LS-SVM µs per pair, batched over 100..10 000 pairs, for the 2D system (Eq. 6
  is 6×6: one robot vertex and four box corners) and the manipulator system
  (11×11: two capsule end points and eight box corners), with the dense Eq. 6
  solved in the same process as baselines (batched, and pair by pair);
* µs per QP-SVM solve for every installed qpsolvers backend;
* wall time per Ipopt iteration of examples/holonomic.toml including the
  hyperplane updates, and the share spent in updates.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np



import sephyr
from sephyr.environment import describe_line
from sephyr.plugins.hyperplanes.lssvm import lssvm_dense_reference, lssvm_hyperplanes
from sephyr.plugins.hyperplanes.qp import QPSVM, installed_qp_backends
from sephyr.shapes import Box, Capsule

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, repeat: int = 7) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def lssvm_case(dim: int, pairs: int, rng) -> tuple:
    if dim == 2:
        robot = rng.uniform(-2, 2, size=(pairs, 1, 2)) + np.array([3.0, 0])
        box = Box([0, 0], [0.6, 0.5]).vertices
    else:
        ends = [Capsule(rng.uniform(-1, 1, 3) + [3, 0, 0], rng.uniform(-1, 1, 3) + [3, 0, 0], 0.05).vertices for _ in range(pairs)]
        robot = np.array(ends)
        box = Box([0, 0, 0], [0.5, 0.4, 0.3]).vertices
    obstacle = np.broadcast_to(box, (pairs,) + box.shape).copy()
    return robot, np.ones(robot.shape[:2], bool), obstacle, np.ones(obstacle.shape[:2], bool)


def dense_batched(robot, obstacle, tau):
    """Eq. 6 as printed, all pairs stacked into one numpy.linalg.solve call."""
    y = np.concatenate([robot, obstacle], axis=1)
    labels = np.concatenate([np.ones(robot.shape[1]), -np.ones(obstacle.shape[1])])
    z = labels[None, :, None] * y
    n = y.shape[1]
    kkt = np.zeros((len(y), n + 1, n + 1))
    kkt[:, 0, 1:] = -labels
    kkt[:, 1:, 0] = labels
    kkt[:, 1:, 1:] = z @ z.transpose(0, 2, 1) + np.eye(n) / tau
    rhs = np.broadcast_to(np.concatenate([[0.0], np.ones(n)]), (len(y), n + 1))
    return np.linalg.solve(kkt, rhs[..., None])


def bench_lssvm(tau: float = 1000.0) -> list[str]:
    rng = np.random.default_rng(0)
    lines = ["LS-SVM (µs per pair)", f"{'system':<22}{'pairs':>7}{'sephyr batched':>16}{'dense Eq.6 batched':>20}{'dense pair loop':>17}{'speed-up vs loop':>18}"]
    for dim, label in ((2, "2D (Eq. 6: 6x6)"), (3, "manipulator (11x11)")):
        for pairs in (100, 1000, 10000):
            rv, rm, ov, om = lssvm_case(dim, pairs, rng)
            ours = best_of(lambda: lssvm_hyperplanes(rv, rm, ov, om, tau)) / pairs
            dense = best_of(lambda: dense_batched(rv, ov, tau)) / pairs
            n_loop = min(pairs, 300)
            loop = best_of(lambda: [lssvm_dense_reference(rv[i], ov[i], tau) for i in range(n_loop)], repeat=3) / n_loop
            lines.append(f"{label:<22}{pairs:>7}{ours * 1e6:>16.3f}{dense * 1e6:>20.3f}{loop * 1e6:>17.2f}{loop / ours:>17.0f}x")
    lines.append("  paper: 8.71 µs per 11x11 solve (lapacklu); target: <= 1 µs per pair batched")
    return lines


def bench_qp(n: int = 300) -> list[str]:
    rng = np.random.default_rng(1)
    box = Box([0, 0], [0.6, 0.5]).vertices
    angles = rng.uniform(0, 2 * np.pi, n)
    robot = (np.column_stack([np.cos(angles), np.sin(angles)]) * rng.uniform(0.8, 2.0, (n, 1)))[:, None, :]
    obstacle = np.broadcast_to(box, (n, 4, 2)).copy()
    rm, om = np.ones((n, 1), bool), np.ones((n, 4), bool)
    lines = ["QP-SVM (µs per solve, 2D point vs box, KKT verification included)", f"{'backend':<12}{'µs/solve':>10}{'verified':>10}"]
    for solver in installed_qp_backends():
        backend = QPSVM(solver=solver)
        backend.solve(robot[:5], rm[:5], obstacle[:5], om[:5])
        t0 = time.perf_counter()
        batch = backend.solve(robot, rm, obstacle, om)
        per = (time.perf_counter() - t0) / n
        lines.append(f"{solver:<12}{per * 1e6:>10.1f}{batch.ok.mean() * 100:>9.0f}%")
    lines.append("  paper: 116.96 µs per solve with ProxQP")
    return lines


def bench_iterations(repeat: int = 15) -> list[str]:
    """Per-iteration wall time, its breakdown, and a baseline without updates."""
    example = ROOT / "examples" / "holonomic.toml"
    config = sephyr.load_config(example)
    frozen = sephyr.load_config(example, ["formulation.update=false"])
    sephyr.solve(config)
    runs, baseline = [], []
    for _ in range(repeat):
        runs.append(sephyr.solve(config))
        baseline.append(sephyr.solve(frozen))
    med = statistics.median
    per_iter = med(r.wall_per_iter_s for r in runs)
    per_iter_frozen = med(r.wall_per_iter_s for r in baseline)
    iters = med(r.iterations for r in runs)

    def share(fn) -> float:
        return med(fn(r) / r.wall_time_s for r in runs) * 100

    lines = [f"Ipopt wall time per iteration, examples/holonomic.toml (median of {repeat} solves)"]
    lines.append(f"  decoupled, hyperplanes updated        {per_iter * 1e3:8.3f} ms/iter  ({iters:.0f} iterations)")
    lines.append(f"  same NLP, hyperplanes frozen (base)   {per_iter_frozen * 1e3:8.3f} ms/iter  ({med(r.iterations for r in baseline):.0f} iterations)")
    lines.append(f"  ratio updated / frozen                {per_iter / per_iter_frozen:8.2f}")
    lines.append("  where the time of an updated solve goes:")
    lines.append(f"    hyperplane updates (distances, classifiers, filters)  {share(lambda r: r.hyperplanes['t_update_s']):5.1f} %")
    lines.append(f"      of which QP-SVM solves                                {share(lambda r: r.t_qp_s):5.1f} %")
    lines.append(f"      of which LS-SVM solves                                {share(lambda r: r.t_ls_s):5.1f} %")
    lines.append(f"    iteration callback overhead (CasADi -> Python)        {share(lambda r: r.solver_stats['t_wall_callback'] - r.hyperplanes['t_update_s']):5.1f} %")
    lines.append(f"    NLP function evaluations (g, jac_g, hess_l, f)        {share(lambda r: sum(v for k, v in r.solver_stats.items() if k.startswith('t_wall_nlp'))):5.1f} %")
    lines.append("  paper: 0.69 ms per iteration ([0.15, 0.15, 5°], ma27, i7-10810U)")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("lssvm", "qp", "iterations"))
    args = parser.parse_args(argv)
    print(f"machine: {describe_line()}\n")
    parts = {"lssvm": bench_lssvm, "qp": bench_qp, "iterations": bench_iterations}
    for name, fn in parts.items():
        if args.only in (None, name):
            print("\n".join(fn()), end="\n\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
