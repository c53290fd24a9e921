"""The bridges against sephyr's own NLP and the hand-written coupled rockit formulation (python benchmarks/bridges.py).

On the paper's 2D scenes (random rectangles, ``--obstacles`` of them, seeds
``--seeds`` x pairs 0..1; examples/holonomic.toml's settings: N = 30, T = 10 s,
swept hyperplanes), each scene is solved four ways in one process:

* ``own`` — sephyr's own NLP (one :class:`sephyr.Planner`, warmed up first);
* ``opti`` — the problem written in ``casadi.Opti`` (examples/bridge_opti.py), bridged;
* ``rockit`` — the problem written in rockit (examples/bridge_rockit.py), bridged;
* ``coupled, samples`` — the same Ocp with the coupled formulation written into it
  (``sephyr.bridges.coupled_rockit``): a plane per control-grid point, the shape
  of rockit's own hyperplane example;
* ``coupled, swept`` — the same with a plane per interval held at both ends (the
  bridges' swept rows, as decision variables).

Every success is certified by exact geometry at the samples and at 10
sub-steps per interval (the coupled one with the same certificate, applied
to its solution).  Printed: successes, median solve time (the solver call,
hyperplane updates included), its ratio to ``own``, median build time (the
Ocp's transcription and the bridge; for the coupled Ocp its first
``ocp.solve()`` less the second), the median of both together and its
ratio to ``own``'s, iterations, and the largest relative objective gap to
``own``.
"""

from __future__ import annotations

import argparse
import functools
import runpy
import statistics
import time

import numpy as np
import sephyr
from sephyr.bridges import RockitBridge, coupled_rockit
from sephyr.certify import certification_backend, posed_distances
from sephyr.manager import default_manager
from sephyr.shapes import Circle, Primitives
from sephyr.studies.provenance import describe_line
from speed import HOLONOMIC, ROOT

OPTI = runpy.run_path(str(ROOT / "examples" / "bridge_opti.py"))
ROCKIT = runpy.run_path(str(ROOT / "examples" / "bridge_rockit.py"))
IPOPT = {"max_iter": 500, "constr_mult_init_max": 0.0}  # examples/holonomic.toml's
CONFIG = {"solver": {"name": "ipopt", "options": IPOPT}}
DISC = [Circle([0.0, 0.0], 0.2)]
CERTIFIER = certification_backend("auto", default_manager())


def rockit_ocp(scene, expand: bool = False):
    ocp, p = ROCKIT["holonomic"](scene.start, scene.goal)
    ocp.solver("ipopt", {**ROCKIT["IPOPT"], **{f"ipopt.{k}": v for k, v in IPOPT.items()}, "expand": expand})
    return ocp, p


def bridged_opti(scene) -> dict:
    t0 = time.perf_counter()
    opti, X = OPTI["build"](scene.start, scene.goal)
    bridge = OPTI["bridged"](opti, X, scene.obstacles, config=CONFIG)
    build = time.perf_counter() - t0
    sol = bridge.solve()
    return row(sol.success, sol.wall_time_s, build, sol.iterations, sol.objective)


def bridged_rockit(scene) -> dict:
    t0 = time.perf_counter()
    ocp, _ = rockit_ocp(scene)
    bridge = RockitBridge(ocp, lambda s: s.T, DISC, scene.obstacles, between_samples="swept", config=CONFIG)
    build = time.perf_counter() - t0
    bridge.solve()
    sol = bridge.last
    return row(sol.success, sol.wall_time_s, build, sol.iterations, sol.objective)


def coupled(scene, between_samples: str) -> dict:
    """The coupled Ocp, solved by rockit with ``expand`` (SX evaluation: the stronger baseline); certified like
    the bridges' solutions (exact distances at the samples and at rockit's 10 sub-steps per interval). The first
    ``ocp.solve()`` builds the Opti and its solver; the second, from the same initial guess, is the solve."""
    ocp, p = rockit_ocp(scene, expand=True)
    coupled_rockit(ocp, lambda s: s.T, DISC, scene.obstacles, between_samples=between_samples)
    t0 = time.perf_counter()
    solve_or_not(ocp)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = solve_or_not(ocp)
    solve = time.perf_counter() - t0
    stats = sol.stats
    _, path = sol.sample(p, grid="control")
    _, fine = sol.sample(p, grid="integrator", refine=10)
    safe = min(clearance(path, scene), clearance(fine, scene)) >= -1e-6  # certify.tolerance's default
    objective = float(np.sum(np.diff(path, axis=0) ** 2)) / (10.0 / 30) ** 2
    return row(bool(stats["success"]) and safe, solve, first - solve, int(stats["iter_count"]), objective)


def solve_or_not(ocp):
    try:
        return ocp.solve()
    except RuntimeError:  # rockit raises when Ipopt does not converge: a failure, with its statistics
        return ocp.non_converged_solution


def clearance(points: np.ndarray, scene) -> float:
    """The disc's smallest exact signed distance from the obstacles at ``points`` (K, 2), Coal cross-checked."""
    disc = Primitives.from_shapes(DISC)
    posed = disc.with_vertices(np.asarray(points, dtype=float).reshape(-1, 1, 1, 2))
    return float(posed_distances(posed, scene, CERTIFIER)[0].min())


def row(success: bool, solve: float, build: float, iterations: int, objective: float) -> dict:
    return {"success": success, "solve": solve, "build": build, "iterations": iterations, "objective": objective}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--obstacles", type=int, default=10)
    parser.add_argument("--seeds", type=int, nargs=2, default=[10, 20], help="seed range [first, last)")
    parser.add_argument("--no-coupled", action="store_true", help="leave out the coupled rockit formulation")
    args = parser.parse_args()
    print(describe_line())
    scenes = []
    planner = None
    for seed in range(*args.seeds):
        for pair in (0, 1):
            sets = [f"scenario.obstacles={args.obstacles}", f"scenario.seed={seed}", f"scenario.pair={pair}"]
            cfg = sephyr.load_config(str(HOLONOMIC), sets)
            planner = planner or sephyr.Planner(cfg)
            scenes.append((planner.scene_from(cfg), cfg))
    planner.solve()  # warm-up
    ways = {"opti": bridged_opti, "rockit": bridged_rockit}
    if not args.no_coupled:
        ways["coupled, samples"] = functools.partial(coupled, between_samples="samples")
        ways["coupled, swept"] = functools.partial(coupled, between_samples="swept")
    rows: dict[str, list[dict]] = {"own": [], **{w: [] for w in ways}}
    for i, (scene, cfg) in enumerate(scenes):
        r = planner.solve(scene, config=cfg)
        rows["own"].append(row(r.success, r.wall_time_s, r.build_time_s, r.iterations, r.objective))
        for way, fn in ways.items():
            rows[way].append(fn(scene))
        print(f"  scene {i + 1}/{len(scenes)}: " + ", ".join(f"{w} {v[-1]['iterations']}" for w, v in rows.items()))
    own = rows["own"]
    print(f"\n{len(scenes)} scenes, m = {args.obstacles}")
    header = ("success", "solve ms", "vs own", "build ms", "total ms", "vs own", "iters", "same iters", "max |dOpt|")
    widths = (8, 9, 7, 9, 9, 7, 6, 10, 11)
    print(f"{'':16s} " + " ".join(f"{h:>{w}s}" for h, w in zip(header, widths, strict=True)))
    own_solve = statistics.median(r["solve"] for r in own)
    own_total = statistics.median(r["solve"] + r["build"] for r in own)
    for way, values in rows.items():
        solve = statistics.median(r["solve"] for r in values)
        total = statistics.median(r["solve"] + r["build"] for r in values)
        same = sum(a["iterations"] == b["iterations"] for a, b in zip(values, own, strict=True))
        both = [(a, b) for a, b in zip(values, own, strict=True) if a["success"] and b["success"]]
        gap = max((abs(a["objective"] - b["objective"]) / abs(b["objective"]) for a, b in both), default=float("nan"))
        print(
            f"{way:16s} {sum(r['success'] for r in values):>4d}/{len(values):<3d} {1e3 * solve:9.2f} "
            f"{solve / own_solve:7.2f} {1e3 * statistics.median(r['build'] for r in values):9.1f} "
            f"{1e3 * total:9.1f} {total / own_total:7.1f} "
            f"{statistics.median(r['iterations'] for r in values):6.0f} {same:>10d} {gap:11.2e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
