"""End to end: configs in, certified trajectories out."""

from __future__ import annotations

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT, scene_config
from sephyr.motion import MOTION_KEYS, motion_from_config
from sephyr.shapes import shape_from_config
from sephyr.solve import build

coal_reference = pytest.importorskip("coal_reference")
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))


def exact_min_clearance(result: sephyr.Result) -> float:
    """Clearance of the holonomic robot's circle at the samples, from Coal (moving obstacles where they are then)."""
    radius = result.config["robot"]["radius"]
    best = np.inf
    for state, t in zip(result.trajectory, result.times, strict=True):
        for table in result.scene["obstacles"]:
            ob = shape_from_config({k: v for k, v in table.items() if k not in MOTION_KEYS}, "obstacle")
            motion = motion_from_config(table, "obstacle", ob.dim)
            shift = motion.displacement(t + result.scene.get("time", 0.0))[0] if motion else 0.0
            best = min(
                best,
                coal_reference.signed_distance(
                    np.array([state[:2]]), radius, "point", ob.vertices + shift, ob.inflation, ob.core
                ),
            )
    return best


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_examples_solve_and_are_collision_free(example):
    result = sephyr.solve(example)
    assert result.success, result.summary()
    assert result.min_clearance >= -1e-6
    start = np.array(result.scene["start"])
    np.testing.assert_allclose(
        np.array(result.trajectory[0])[: len(start)], start, atol=1e-8
    )  # rows start with the configuration
    if result.config["robot"]["name"] == "holonomic2d":  # arms: tests/test_robots.py checks them link by link with Coal
        assert exact_min_clearance(result) == pytest.approx(result.min_clearance, abs=1e-6)
        np.testing.assert_allclose(result.trajectory[-1], result.scene["goal"], atol=1e-6)


def test_holonomic_example_starts_in_collision_and_ends_free():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml")
    pipe = build(config)
    scene = pipe.scenario.build(pipe.robot)
    ocp = pipe.transcription.transcribe(pipe.robot, scene)
    ocp.load(scene)
    from sephyr.certify import distances

    initial = distances(ocp, ocp.state_values(ocp.nlp.bounds()["x0"]), pipe.certifier)
    assert initial.min() < -0.1  # the straight line runs through an obstacle
    result = sephyr.solve(config)
    assert result.success and result.n_ls + result.hyperplanes["n_ls_init"] > 0


def test_result_has_the_contract_fields():
    result = sephyr.solve(ROOT / "examples" / "holonomic.toml").to_dict()
    for key in (
        "success",
        "status",
        "iterations",
        "wall_time_s",
        "wall_per_iter_s",
        "objective",
        "n_ls",
        "n_qp",
        "t_ls_s",
        "t_qp_s",
        "min_clearance",
        "trajectory",
        "controls",
        "config",
    ):
        assert key in result, key
    assert len(result["trajectory"]) == 31 and len(result["controls"]) == 30
    cfg = result["config"]
    assert cfg["filters"] == {
        "broad_phase_ls": 0.15,
        "broad_phase_qp": 0.15,
        "trust_region_deg": 5.0,
        "collision_tolerance": 1e-6,
        "eligible": "distance_or_slack",
    }
    assert cfg["hyperplanes"]["collision_free"] == {"backend": "closest_points", "tolerance": 1e-9}
    assert cfg["certify"]["tolerance"] == 1e-6
    json.dumps(result, allow_nan=False)  # strict JSON
    # the resolved config alone reproduces the scene
    from sephyr.result import json_safe

    again = sephyr.load_config(cfg)
    assert json_safe(again.to_dict()) == cfg


def test_decoupled_nlp_is_sparse():
    """The live parameters (hyperplanes) must not densify the Jacobian or the Hessian (pitfalls.md)."""
    from sephyr.casadi_bridge import casadi_problem
    from sephyr.engine import HyperplaneEngine

    pipe = build(sephyr.load_config(ROOT / "examples" / "holonomic.toml"))
    scene = pipe.scenario.build(pipe.robot)
    ocp = pipe.transcription.transcribe(pipe.robot, scene)
    engine = HyperplaneEngine(
        pipe.robot.primitive_layout(),
        scene.obstacle_primitives,
        ocp.n_samples,
        pipe.in_collision,
        pipe.collision_free,
        pipe.broad_phase,
        pipe.filters,
    )
    pipe.formulation.apply(ocp, engine)
    problem = casadi_problem(ocp.nlp)
    x, p, g = problem["x"], problem["p"], problem["g"]
    assert x.is_symbolic() and isinstance(g, ca.SX)  # one SX problem: no Python inside function evaluations
    jac = ca.Function("j", [x, p], [ca.jacobian(g, x)]).sparsity_out(0)
    # each collision row depends on the 2 position variables of one sample only
    block = ocp.nlp.constraint_blocks["collision"]
    rows = np.array(jac.get_triplet()[0])
    assert np.count_nonzero((rows >= block.start) & (rows < block.start + block.size)) == 2 * block.size
    lam = ca.SX.sym("lam", g.numel())
    hess = ca.Function("h", [x, p, lam], [ca.hessian(problem["f"] + ca.dot(lam, g), x)[0]]).sparsity_out(0)
    assert hess.nnz() <= 2 * 30  # only the control cost Σ‖v‖² is curved
    assert jac.nnz() < 0.05 * jac.numel()


def test_casadi_reads_parameters_through_the_buffer():
    """The hyperplane update writes into the solver's parameter array mid-solve: CasADi must read it in place."""
    from sephyr.casadi_bridge import parameters_read_through_buffer

    assert parameters_read_through_buffer()


def test_polygon_and_circle_obstacles():
    obstacles = [
        {"shape": "polygon", "vertices": [[3, 3], [5, 3.5], [4.5, 5.5], [2.8, 4.6]]},
        {"shape": "circle", "center": [7.0, 6.8], "radius": 0.7},
        {"shape": "box", "center": [6.0, 2.0], "size": [1.0, 0.6], "rotation": 30.0},
    ]
    result = sephyr.solve(scene_config(obstacles))
    assert result.success, result.summary()
    assert exact_min_clearance(result) >= -1e-6


def test_no_obstacles_gives_the_straight_line():
    result = sephyr.solve(scene_config([]))
    assert result.success
    traj = np.array(result.trajectory)
    np.testing.assert_allclose(traj, np.linspace([0.5, 0.5], [9.5, 9.5], 31), atol=1e-6)
    assert result.objective == pytest.approx(30 * 2 * (0.9**2), rel=1e-6)


def test_random_rectangles_are_deterministic_and_clear_of_endpoints():
    from sephyr.plugins.scenarios.random_rectangles import RandomRectangles, start_goal

    a = RandomRectangles(obstacles=10, seed=3).rectangles(0.2)
    b = RandomRectangles(obstacles=10, seed=3, pair=7).rectangles(0.2)
    assert [x.to_config() for x in a] == [x.to_config() for x in b]
    assert [x.to_config() for x in a] != [x.to_config() for x in RandomRectangles(obstacles=10, seed=4).rectangles(0.2)]
    for box in a:
        sides = np.ptp(box.vertices, axis=0)
        assert np.all((sides >= 0.3 - 1e-12) & (sides <= 0.8 + 1e-12))
        assert box.vertices.min() >= 0 and box.vertices.max() <= 10
    np.testing.assert_allclose(start_goal(0, 10.0)[0], [0, 0])
    np.testing.assert_allclose(start_goal(9, 10.0)[0], [10, 10])
    np.testing.assert_allclose(start_goal(3, 10.0), [[0, 20 / 3], [10, 10 - 20 / 3]])


def test_solve_is_deterministic():
    a = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    b = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    assert a.iterations == b.iterations and a.objective == pytest.approx(b.objective, abs=1e-9)


def test_every_qp_backend_solves_the_example():
    """Every qpsolvers backend, and the closest-point plane that needs none, reach the same optimum."""
    from sephyr.plugins.hyperplanes.qp import installed_qp_backends

    objectives = {}
    tables = {s: f'{{backend="qp", solver="{s}"}}' for s in installed_qp_backends()} | {
        "closest_points": '{backend="closest_points"}'
    }
    for name, table in tables.items():
        r = sephyr.solve(
            sephyr.load_config(ROOT / "examples" / "holonomic.toml", [f"hyperplanes.collision_free={table}"])
        )
        assert r.success, (name, r.summary())
        objectives[name] = r.objective
    values = np.array(list(objectives.values()))
    assert values.max() - values.min() < 1e-3 * values.min(), objectives


# -- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "override, fragment",
    [
        ("transcription.N=0", "transcription.N"),
        ("transcription.horizon=-1.0", "transcription.horizon"),
        ("robot.radius=-0.1", "robot.radius"),
        ('robot.name="hexapod"', "'holonomic2d'"),
        ("filters.trust_region_deg=-5.0", "filters.trust_region_deg"),
        ("filters.broad_phase_ls=nan", "filters.broad_phase_ls"),
        ("scenario.pair=10", "scenario.pair"),
        ("scenario.colour=1", "scenario.colour"),
        ("robots.radius=1.0", "robots"),
        ('hyperplanes.collision_free.solver="gurobi"', "hyperplanes.collision_free.solver"),
        ('solver.ipopt.options.linear_solver="ma27"', "HSL"),
        # a close name is suggested; the problem says what is wrong
        ('hyperplanes.in_collision.backend="lsvm"', "did you mean 'lssvm'?"),
        ('robot.name="holonomic"', "did you mean 'holonomic2d'?"),
        ("transcription.horizn=3", "did you mean 'horizon'?"),
        ("filtres.x=1", "did you mean 'filters'?"),
        (
            'hyperplanes.collision_free={backend="qp", solver="proxqpp"}',
            "qpsolvers has no backend 'proxqpp'; did you mean 'proxqp'?",
        ),
        ("transcription.N=30.5", "got 30.5 (float), not an integer; accepted: an integer (in [1, 10000])"),
    ],
)
def test_bad_values_name_the_key(override, fragment):
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", [override]))
    assert fragment in str(info.value)


def test_start_inside_an_obstacle_is_bad_input():
    config = scene_config([{"shape": "box", "center": [0.5, 0.5], "size": [1, 1]}])
    with pytest.raises(sephyr.ConfigError, match=r"scenario\.start"):
        sephyr.solve(config)


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "sephyr.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_solve_writes_json_and_exits_0(tmp_path):
    out = tmp_path / "result.json"
    proc = run_cli("solve", "examples/holonomic.toml", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "collision-free" in proc.stdout
    data = json.loads(out.read_text())
    assert data["success"] and data["min_clearance"] >= -1e-6


def test_cli_failure_exits_1_and_still_writes_json(tmp_path):
    out = tmp_path / "result.json"
    proc = run_cli("solve", "examples/holonomic.toml", "--out", str(out), "--set", "solver.ipopt.options.max_iter=2")
    assert proc.returncode == 1
    data = json.loads(out.read_text())
    assert not data["success"] and data["status"] == "Maximum_Iterations_Exceeded" and data["reason"]


def test_cli_bad_input_exits_2_with_key_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "examples" / "holonomic.toml").read_text().replace("radius = 0.2", "radius = -0.2"))
    proc = run_cli("solve", str(bad))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "robot.radius (line 5)" in proc.stderr and "> 0" in proc.stderr


@pytest.mark.parametrize("text", ["[robot\nname = 1", "robot = 3", "\x00\x01garbage", ""])
def test_cli_garbage_exits_2(tmp_path, text):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = run_cli("solve", str(bad))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "sephyr: error" in proc.stderr


def test_cli_missing_file_and_bad_set():
    assert run_cli("solve", "no/such/file.toml").returncode == 2
    proc = run_cli("solve", "examples/holonomic.toml", "--set", "nodot")
    assert proc.returncode == 2 and "--set" in proc.stderr


def test_cli_check_prints_resolved_config():
    import tomllib

    proc = run_cli("check", "examples/holonomic.toml", "--set", "transcription.N=12")
    assert proc.returncode == 0
    assert tomllib.loads(proc.stdout)["transcription"]["N"] == 12
    assert (
        json.loads(run_cli("check", "examples/holonomic.toml", "--set", "transcription.N=12", "--json").stdout)[
            "transcription"
        ]["N"]
        == 12
    )


def test_cli_plugins_lists_every_kind():
    proc = run_cli("plugins")
    assert proc.returncode == 0
    for kind in ("hyperplane:", "broad_phase:", "transcription:", "formulation:", "nlp_solver:", "robot:", "scenario:"):
        assert kind in proc.stdout
    assert "proxqp" in proc.stdout


def test_velocity_bound_is_respected():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["robot.max_speed=1.2"])
    result = sephyr.solve(config)
    assert result.success
    assert np.abs(np.array(result.controls)).max() <= 1.2 + 1e-7
    assert result.config["robot"]["max_speed"] == 1.2


def test_solver_failure_is_a_result_not_an_exception():
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["solver.ipopt.options.max_iter=1"])
    result = sephyr.solve(config)
    assert not result.success and result.status == "Maximum_Iterations_Exceeded"
    assert result.reason and result.iterations == 1 and result.finish == {}


def test_a_failed_decoupled_solve_gets_one_frozen_finish_and_reports_both_statuses():
    finish = ["solver.ipopt.options.max_iter=3", "formulation.frozen_finish=true"]
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", finish))
    assert result.finish["first_status"] == "Maximum_Iterations_Exceeded" and result.finish["first_iterations"] == 3
    assert result.iterations > 3  # both solves counted
    assert result.first_solver_status == "Maximum_Iterations_Exceeded"
    if not result.success:
        assert "then with the hyperplanes frozen" in result.reason
    coupled = sephyr.solve(
        sephyr.load_config(
            ROOT / "examples" / "holonomic.toml", ["solver.ipopt.options.max_iter=3", 'formulation.name="coupled"']
        )
    )
    assert coupled.finish == {}  # planes that are variables never move between iterations: nothing to freeze


def test_strict_collision_test_flip_flop_regression():
    """With the paper's strict 'distance < 0' test this scene ends in Ipopt's restoration failure
    (LS-SVM and QP-SVM planes alternate while iterates sit 1e-9 m inside); the default tolerance solves it."""
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["scenario.seed=5", "scenario.pair=0"])
    result = sephyr.solve(config)
    assert result.success and result.iterations < 20


@pytest.mark.parametrize("example", ["holonomic.toml", "ur5.toml"])
def test_cli_plot_writes_a_png(tmp_path, example):
    pytest.importorskip("matplotlib")
    out = tmp_path / "figure.png"
    proc = run_cli("solve", f"examples/{example}", "--plot", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_cli_construction_error_from_set_points_at_set_not_the_file():
    """A value given with --set that only a plugin's constructor rejects is not blamed on the file's line."""
    proc = run_cli("solve", "examples/holonomic.toml", "--set", 'hyperplanes.collision_free.solver="gurobi"')
    assert proc.returncode == 2
    assert "hyperplanes.collision_free.solver (from --set)" in proc.stderr and "(line" not in proc.stderr


def test_a_single_interval_solves():
    """N = 1: per-row bounds of a one-column variable block (found by the config fuzzer)."""
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["transcription.N=1"]))
    assert len(result.controls) == 1 and result.status


def test_summary_names_the_backends_of_both_slots():
    """The summary counts per slot with the backends' own names, not the paper's (LS-SVM / QP-SVM)."""
    default = sephyr.solve(ROOT / "examples" / "holonomic.toml").summary()
    assert "in collision (lssvm," in default and "collision-free (closest_points," in default
    qp = sephyr.solve(
        sephyr.load_config(
            ROOT / "examples" / "holonomic.toml", ['hyperplanes.collision_free={backend="qp", solver="daqp"}']
        )
    ).summary()
    assert "collision-free (qp: daqp," in qp


def test_result_reads_back_repr_is_short_and_arrays_are_numpy(tmp_path):
    result = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    path = tmp_path / "result.json"
    result.write(path)
    again = sephyr.Result.read(path)
    assert (
        again.trajectory == result.trajectory and again.objective == result.objective and again.config == result.config
    )
    assert again.min_clearance_continuous == result.min_clearance_continuous and again.final_time_s is None
    assert len(repr(result)) < 250 and "Solve_Succeeded" in repr(result)
    assert (
        result.state_array.shape == (31, 2)
        and result.control_array.shape == (30, 2)
        and result.time_array.shape == (31,)
    )
    np.testing.assert_array_equal(result.state_array[-1], result.scene["goal"])
    result.plot(tmp_path / "plot.png")
    assert (tmp_path / "plot.png").stat().st_size > 1000


def test_read_restores_non_finite_numbers(tmp_path):
    result = sephyr.solve(scene_config([]))  # no obstacles: clearances are infinite
    result.write(tmp_path / "r.json")
    assert '"inf"' in (tmp_path / "r.json").read_text()
    assert sephyr.Result.read(tmp_path / "r.json").min_clearance == float("inf")


def test_an_absent_qp_backend_gets_no_suggestion():
    """'gurobi' is a real qpsolvers backend, just not installed: no 'did you mean'."""
    with pytest.raises(sephyr.ConfigError) as info:
        sephyr.solve(
            sephyr.load_config(
                ROOT / "examples" / "holonomic.toml", ['hyperplanes.collision_free={backend="qp", solver="gurobi"}']
            )
        )
    assert "qpsolvers backend 'gurobi' is not installed" in str(info.value) and "did you mean" not in str(info.value)


def test_cli_version_verbose_and_check(tmp_path):
    import tomllib

    assert run_cli("--version").stdout.strip() == f"sephyr {sephyr.__version__}"
    verbose = run_cli("solve", "examples/holonomic.toml", "-v")
    assert verbose.returncode == 0 and "iter    objective" in verbose.stdout  # Ipopt's own iteration log
    checked = run_cli("check", "examples/holonomic.toml", "--set", "transcription.N=20")
    assert checked.returncode == 0
    printed = tomllib.loads(checked.stdout)  # the TOML a user edits, every default filled in
    assert printed["transcription"]["N"] == 20 and printed["robot"]["max_speed"] == float("inf")
    assert (
        sephyr.load_config(printed).data
        == sephyr.load_config(ROOT / "examples" / "holonomic.toml", ["transcription.N=20"]).data
    )
    strict = run_cli("check", "examples/holonomic.toml", "--json")
    assert (
        json.loads(strict.stdout, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))["robot"][
            "max_speed"
        ]
        == "inf"
    )
    assert "path to the TOML config" in run_cli("check", "--help").stdout


def test_cli_report_refuses_a_missing_folder_and_an_unknown_baseline(tmp_path):
    assert run_cli("report", str(tmp_path / "nowhere")).returncode == 2
    out = tmp_path / "study"
    assert run_cli("study", "studies/smoke.toml", "--out", str(out), "--no-progress").returncode == 0
    assert run_cli("report", str(out)).returncode == 0
    before = (out / "report.md").read_text()
    proc = run_cli("report", str(out), "--baseline", "decoupledd")
    assert proc.returncode == 2 and "did you mean 'decoupled'?" in proc.stderr
    assert (out / "report.md").read_text() == before  # nothing overwritten
    json.loads((out / "report.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


def test_cli_stops_quietly_when_its_reader_goes_away(capsys, monkeypatch):
    """`sephyr solve ... | head -1`: a closed pipe is not an internal error."""
    from sephyr import cli

    class ClosedPipe:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            pass

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert cli.main(["solve", str(ROOT / "examples" / "holonomic.toml")]) == 1
    assert "internal error" not in capsys.readouterr().err


def test_cli_bad_obstacle_exits_2_with_key_and_line_and_python_gets_both_error_kinds(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "examples" / "explicit_shapes.toml").read_text().replace("radius = 0.4", "radius = -0.4"))
    proc = run_cli("solve", str(bad))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "scenario.obstacles[2].radius (line 24): negative radius -0.4" in proc.stderr
    with pytest.raises(sephyr.GeometryError) as info:
        sephyr.solve(sephyr.load_config(bad))
    # one error, both kinds: sephyr's ConfigError and the geometry layer's own
    assert isinstance(info.value, sephyr.ConfigError) and isinstance(info.value, sephyr.shapes.GeometryError)


def test_cli_inter_sample_collision_exits_1_and_the_plot_marks_it(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sephyr.plotting import _mark_inter_sample_collision

    out = tmp_path / "result.json"
    sample_only = ["--set", 'formulation.between_samples="samples"']
    proc = run_cli(
        "solve", "examples/holonomic.toml", *sample_only, "--out", str(out), "--plot", str(tmp_path / "p.png")
    )
    assert proc.returncode == 1 and "inter_sample_collision" in proc.stdout
    result = sephyr.Result.read(out)
    assert result.status == "inter_sample_collision" and not result.success
    _, ax = plt.subplots()
    _mark_inter_sample_collision(ax, result)
    (label,) = ax.get_legend_handles_labels()[1]
    k = result.certificate["worst_pair_continuous"]["interval"]
    assert label == f"penetration {-result.min_clearance_continuous:.3g} m between samples {k} and {k + 1}"
    plt.close("all")
