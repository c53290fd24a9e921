"""Hyperplane and per-iteration timings (issue targets; run: python benchmarks/hyperplanes.py).

Prints:
* LS-SVM µs per pair, batched over 100..10 000 pairs, for the 2D system (Eq. 6
  is 6×6: one robot vertex and four box corners) and the manipulator system
  (11×11: two capsule end points and eight box corners), with the dense Eq. 6
  solved in the same process as baselines (batched, and pair by pair);
* µs per QP-SVM solve for every installed qpsolvers backend;
* the ``closest_points`` backend (the same max-margin normal without a QP):
  µs per call and per pair at 1..1 000 pairs for the paper's primitive
  pairs, with daqp (the fastest QP backend) in the same process;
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
from sephyr.plugins.hyperplanes.closest_points import ClosestPoints
from sephyr.plugins.hyperplanes.lssvm import lssvm_hyperplanes
from sephyr.plugins.hyperplanes.qp import QPSVM, installed_qp_backends
from sephyr.shapes import Box, Capsule
from sephyr.studies.provenance import describe_line

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, *args, repeat: int = 7) -> float:
    """The fastest of ``repeat`` calls of ``fn(*args)``, after one warm-up call."""
    fn(*args)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return min(times)


def dense_pair_loop(robot, obstacle, tau: float, n: int) -> list:
    """Eq. 6 as printed, solved pair by pair (one numpy.linalg.solve per pair, as the paper's per-pair solve)."""
    return [dense_batched(robot[i : i + 1], obstacle[i : i + 1], tau) for i in range(n)]


def lssvm_case(dim: int, pairs: int, rng) -> tuple:
    if dim == 2:
        robot = rng.uniform(-2, 2, size=(pairs, 1, 2)) + np.array([3.0, 0])
        box = Box([0, 0], [0.6, 0.5]).vertices
    else:
        ends = [
            Capsule(rng.uniform(-1, 1, 3) + [3, 0, 0], rng.uniform(-1, 1, 3) + [3, 0, 0], 0.05).vertices
            for _ in range(pairs)
        ]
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
    lines = [
        "LS-SVM (µs per pair)",
        f"{'system':<22}{'pairs':>7}{'sephyr batched':>16}"
        f"{'dense Eq.6 batched':>20}{'dense pair loop':>17}{'speed-up vs loop':>18}",
    ]
    for dim, label in ((2, "2D (Eq. 6: 6x6)"), (3, "manipulator (11x11)")):
        for pairs in (100, 1000, 10000):
            rv, rm, ov, om = lssvm_case(dim, pairs, rng)
            ours = best_of(lssvm_hyperplanes, rv, rm, ov, om, tau) / pairs
            dense = best_of(dense_batched, rv, ov, tau) / pairs
            n_loop = min(pairs, 300)
            loop = best_of(dense_pair_loop, rv, ov, tau, n_loop, repeat=3) / n_loop
            lines.append(
                f"{label:<22}{pairs:>7}{ours * 1e6:>16.3f}{dense * 1e6:>20.3f}{loop * 1e6:>17.2f}{loop / ours:>17.0f}x"
            )
    lines.append("  paper: 8.71 µs per 11x11 solve (lapacklu); target: <= 1 µs per pair batched")
    return lines


def swept_rectangle_pairs(n: int, rng) -> tuple:
    """A 0.6 x 0.4 m rectangle at both ends of an interval (turned up to 0.3 rad, moved up to 0.1 m: the
    8-vertex hull of a swept turning footprint) against a 0.6 m box 0.2-0.8 m away, ``n`` random pairs."""
    local = Box([0, 0], [0.6, 0.4]).vertices
    turn = rng.uniform(0, 2 * np.pi, n)
    turned = turn + rng.uniform(-0.3, 0.3, n)

    def posed(angle, shift):
        c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
        x, y = local[:, 0][None], local[:, 1][None]
        return np.stack([c * x - s * y, s * x + c * y], axis=2) + shift[:, None, :]

    robot = np.concatenate([posed(turn, np.zeros((n, 2))), posed(turned, rng.uniform(-0.1, 0.1, (n, 2)))], axis=1)
    direction = rng.uniform(0, 2 * np.pi, n)
    centre = np.column_stack([np.cos(direction), np.sin(direction)]) * rng.uniform(1.0, 1.6, (n, 1))
    obstacle = Box([0, 0], [0.6, 0.6]).vertices[None] + centre[:, None, :]
    return robot, np.ones((n, 8), bool), obstacle, np.ones((n, 4), bool)


def bench_qp(n: int = 300) -> list[str]:
    rng = np.random.default_rng(1)
    box = Box([0, 0], [0.6, 0.5]).vertices
    angles = rng.uniform(0, 2 * np.pi, n)
    robot = (np.column_stack([np.cos(angles), np.sin(angles)]) * rng.uniform(0.8, 2.0, (n, 1)))[:, None, :]
    obstacle = np.broadcast_to(box, (n, 4, 2)).copy()
    cases = [
        ("point vs box", (robot, np.ones((n, 1), bool), obstacle, np.ones((n, 4), bool))),
        ("swept rect vs box", swept_rectangle_pairs(n, rng)),
    ]
    lines = [
        "QP-SVM (µs per solve, 2D, batches of 300 pairs, KKT verification included)",
        f"{'backend':<12}" + "".join(f"{label:>20}" for label, _ in cases) + f"{'verified':>10}",
    ]
    for solver in installed_qp_backends():
        backend = QPSVM(solver=solver)
        row, verified = f"{solver:<12}", []
        for _, (rv, rm, ov, om) in cases:
            backend.solve(rv[:5], rm[:5], ov[:5], om[:5])
            t0 = time.perf_counter()
            batch = backend.solve(rv, rm, ov, om)
            row += f"{(time.perf_counter() - t0) / n * 1e6:>20.1f}"
            verified.append(batch.ok.mean())
        lines.append(row + f"{min(verified) * 100:>9.0f}%")
    lines.append("  paper: 116.96 µs per solve with ProxQP; issue 19's target: no QP slower than 200 µs")
    return lines


def closest_points_case(robot: np.ndarray, obstacle: np.ndarray, pairs: int, rng) -> tuple:
    """``pairs`` copies of (robot, obstacle) vertex sets, the robot shifted 0.5-2 units away in a random direction."""
    d = robot.shape[1]
    direction = rng.normal(size=(pairs, 1, d))
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    rv = robot[None] + direction * rng.uniform(0.5, 2.0, size=(pairs, 1, 1)) * (1 + np.abs(obstacle).max())
    ov = np.broadcast_to(obstacle, (pairs,) + obstacle.shape).copy()
    return rv, np.ones(rv.shape[:2], bool), ov, np.ones(ov.shape[:2], bool)


def bench_closest_points() -> list[str]:
    rng = np.random.default_rng(2)
    box2, box3 = Box([0, 0], [0.6, 0.5]).vertices, Box([0, 0, 0], [0.5, 0.4, 0.3]).vertices
    cases = [
        ("2D point vs box", np.zeros((1, 2)), box2),
        ("2D box vs box", Box([0, 0], [0.3, 0.2]).vertices, box2),
        ("3D point vs box", np.zeros((1, 3)), box3),
        ("3D segment vs box", np.array([[0.0, 0, 0], [0.2, 0.1, 0.0]]), box3),
    ]
    backend, daqp = ClosestPoints(), QPSVM(solver="daqp") if "daqp" in installed_qp_backends() else None
    lines = [
        "closest_points (the max-margin normal without a QP): µs per call / per pair",
        f"{'pair':<20}{'pairs':>7}{'µs/call':>10}{'µs/pair':>10}{'daqp µs/call':>14}",
    ]
    for label, robot, obstacle in cases:
        for pairs in (1, 10, 100, 1000):
            args = closest_points_case(robot, obstacle, pairs, rng)
            ours = best_of(backend.solve, *args, repeat=21 if pairs < 1000 else 7)
            qp = best_of(daqp.solve, *args, repeat=3) if daqp is not None and pairs <= 100 else float("nan")
            lines.append(f"{label:<20}{pairs:>7}{ours * 1e6:>10.1f}{ours * 1e6 / pairs:>10.2f}{qp * 1e6:>14.0f}")
    lines.append("  targets: <= 2 µs per pair at 1 000 pairs, <= 30 µs per call at 1-10 pairs")
    return lines


def bench_iterations(repeat: int = 15) -> list[str]:
    """Per-iteration wall time, its breakdown, and a baseline without updates."""
    example = ROOT / "examples" / "holonomic.toml"
    updated = sephyr.Planner(sephyr.load_config(example))
    frozen = sephyr.Planner(sephyr.load_config(example, ["formulation.update=false"]))
    updated.solve(), frozen.solve()
    runs, baseline = [], []
    for _ in range(repeat):
        runs.append(updated.solve())
        baseline.append(frozen.solve())
    med = statistics.median
    per_iter = med(r.wall_per_iter_s for r in runs)
    per_iter_frozen = med(r.wall_per_iter_s for r in baseline)
    iters = med(r.iterations for r in runs)

    def share(fn) -> float:
        return med(fn(r) / r.wall_time_s for r in runs) * 100

    lines = [f"Ipopt wall time per iteration, examples/holonomic.toml (median of {repeat} solves)"]
    lines.append(f"  decoupled, hyperplanes updated        {per_iter * 1e3:8.3f} ms/iter  ({iters:.0f} iterations)")
    lines.append(
        f"  same NLP, hyperplanes frozen (base)   {per_iter_frozen * 1e3:8.3f} ms/iter  "
        f"({med(r.iterations for r in baseline):.0f} iterations)"
    )
    lines.append(f"  ratio updated / frozen                {per_iter / per_iter_frozen:8.2f}")
    lines.append("  where the time of an updated solve goes:")
    lines.append(
        "    hyperplane updates (distances, classifiers, filters)  "
        f"{share(lambda r: r.hyperplanes['t_update_s']):5.1f} %"
    )
    lines.append(f"      of which QP-SVM solves                                {share(lambda r: r.t_qp_s):5.1f} %")
    lines.append(f"      of which LS-SVM solves                                {share(lambda r: r.t_ls_s):5.1f} %")
    lines.append(
        "    iteration callback overhead (CasADi -> Python)        "
        f"{share(lambda r: r.solver_stats['t_wall_callback'] - r.hyperplanes['t_update_s']):5.1f} %"
    )
    lines.append(
        "    NLP function evaluations (g, jac_g, hess_l, f)        "
        f"{share(lambda r: sum(v for k, v in r.solver_stats.items() if k.startswith('t_wall_nlp'))):5.1f} %"
    )
    lines.append("  paper: 0.69 ms per iteration ([0.15, 0.15, 5°], ma27, i7-10810U)")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("lssvm", "qp", "closest_points", "iterations"))
    args = parser.parse_args(argv)
    print(f"machine: {describe_line()}; {time.strftime('%Y-%m-%d')}\n")
    parts = {
        "lssvm": bench_lssvm,
        "qp": bench_qp,
        "closest_points": bench_closest_points,
        "iterations": bench_iterations,
    }
    for name, fn in parts.items():
        if args.only in (None, name):
            print("\n".join(fn()), end="\n\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
