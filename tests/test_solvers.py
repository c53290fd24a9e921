"""Every NLP solver plugin on the examples, certified by exact geometry; the stage-wise view Fatrop is fed."""

from __future__ import annotations

import itertools
import math

import casadi as ca
import numpy as np
import pytest
import sephyr
from conftest import ROOT
from sephyr.casadi_bridge import casadi_problem, settling_distance
from sephyr.errors import ConfigError, SolverError
from sephyr.manager import default_manager
from sephyr.nlp import NLP, SolverOutput, StageLayout
from sephyr.stages import StagewiseView

HOLONOMIC = ROOT / "examples" / "holonomic.toml"
UR5 = ROOT / "examples" / "ur5.toml"
SOLVERS = [name for name, _ in default_manager().registry("nlp_solver")]


def solve(config, solver: str, *sets: str) -> sephyr.Result:
    return sephyr.Planner(sephyr.load_config(config, [f'solver.name="{solver}"', *sets])).solve()


def test_the_built_in_solver_plugins_are_registered():
    assert {"ipopt", "sqpmethod", "fatrop"} <= set(SOLVERS)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_solves_the_decoupled_holonomic_example_to_a_certified_optimum(solver):
    reference = solve(HOLONOMIC, "ipopt")
    result = solve(HOLONOMIC, solver)
    assert result.success, result.summary()
    assert result.collision_free and not result.inter_sample_collision  # exact distances, samples and between
    assert result.min_clearance_continuous >= -1e-6
    assert result.objective == pytest.approx(reference.objective, rel=0.01)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_runs_the_coupled_formulation_and_reports_honestly(solver):
    """The bilinear coupled NLP: Ipopt solves it; a failure of another solver is a result, never a false success."""
    sets = ['formulation.name="coupled"', 'formulation.between_samples="samples"', 'certify.between_samples="warn"']
    if solver == "sqpmethod":
        sets.append("solver.options.max_iter=15")  # it does not converge here: fail fast (50 iterations take 16 s)
    result = solve(HOLONOMIC, solver, *sets)
    if solver == "ipopt":
        assert result.success, result.summary()
    assert result.success == (result.solver_status == "Solve_Succeeded" and result.collision_free)
    # a failure says why in words, a success is the solver's own converged status
    assert result.reason if not result.success else result.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_the_ur5_example_solves_with_ipopt_and_fatrop_and_is_certified(solver):
    result = solve(UR5, solver)
    assert result.success, result.summary()
    assert result.collision_free
    assert result.final_time_s > 0


def test_sqpmethod_on_the_ur5_reports_what_it_reached_and_certifies_it():
    """It does not converge on the arm (docs/solvers.md: 102 s uncapped); capped, it is a certified failure."""
    result = solve(
        UR5, "sqpmethod", "solver.options.max_iter=3", "solver.rounds=1", 'formulation.between_samples="swept"'
    )
    assert not result.success and result.status != "Solve_Succeeded"
    assert result.certificate["backend"] and result.iterations <= 3
    assert np.isfinite(result.min_clearance)


@pytest.mark.parametrize("config", [HOLONOMIC, UR5], ids=["holonomic", "ur5"])
def test_a_fatrop_solution_mapped_back_satisfies_the_nlp_as_built(config):
    """Checked on the NLP sephyr built, not on the stage-wise one Fatrop saw (a lifted T must be one T)."""
    p = planner(config, 'solver.name="fatrop"')
    assert p.solve().success
    nlp, problem = p.ocp.nlp, casadi_problem(p.ocp.nlp)
    params = np.concatenate([nlp.parameter_values(), p.solver.buffered.live()])
    g = np.asarray(ca.Function("g", [problem["x"], problem["p"]], [problem["g"]])(p.final_x, params)).ravel()
    bounds = nlp.bounds()
    assert np.all(g >= bounds["lbg"] - 1e-6) and np.all(g <= bounds["ubg"] + 1e-6)
    assert np.all(p.final_x >= bounds["lbx"] - 1e-6) and np.all(p.final_x <= bounds["ubx"] + 1e-6)


def test_rounds_are_reported_for_solvers_that_update_between_solves():
    result = solve(HOLONOMIC, "fatrop")
    stats = result.solver_stats
    assert stats["rounds"] == len(stats["round_statuses"]) >= 2  # the planes moved after the first solve
    assert stats["round_statuses"][-1] == "Solve_Succeeded"


@pytest.mark.parametrize("solver", ['"fatrop"', '"sqpmethod"', '"sqpmethod"\nsolver.qpsol="daqp"'])
def test_another_round_follows_only_hooks_that_moved_the_planes_last(monkeypatch, solver):
    """A converged round is solved again only when the hooks that ran last in it (Fatrop's: after it; sqpmethod's:
    its last iteration callback, after which it judged convergence) moved the hyperplanes (a failed one always
    is); the last round's left them.  On every plan of the moving example's warm-started closed loop, where
    re-plans start near their answer."""
    from sephyr import casadi_bridge
    from sephyr.engine import HyperplaneEngine
    from sephyr.mpc import run_mpc

    events: list[str] = []
    solve_once, solve_in_rounds, update = (
        casadi_bridge.NlpsolSolver.solve_once,
        casadi_bridge.solve_in_rounds,
        HyperplaneEngine.update,
    )

    def logged_solve(*args, **kwargs):
        events.append("|")
        return solve_in_rounds(*args, **kwargs)

    def logged_round(self, *args, **kwargs):
        events.append("round")
        out = solve_once(self, *args, **kwargs)
        events.append("converged" if out[0].success else "failed")
        return out

    def logged_update(self, sample_vertices):
        w, offset = self.w.copy(), self.offset.copy()
        result = update(self, sample_vertices)
        events.append("kept" if np.array_equal(w, self.w) and np.array_equal(offset, self.offset) else "moved")
        return result

    monkeypatch.setattr(casadi_bridge, "solve_in_rounds", logged_solve)
    monkeypatch.setattr(casadi_bridge.NlpsolSolver, "solve_once", logged_round)
    monkeypatch.setattr(HyperplaneEngine, "update", logged_update)
    sets = [f"solver.name={name}" if i == 0 else name for i, name in enumerate(solver.split("\n"))]
    loop = run_mpc(sephyr.load_config(ROOT / "examples" / "moving.toml", [*sets, "mpc.steps=8"]))
    assert loop.steps and all(step["success"] for step in loop.steps)
    solves = " ".join(events).split("|")[1:]
    assert len(solves) == len(loop.steps)
    for plan, step in zip(solves, loop.steps, strict=True):
        rounds = [r.split() for r in plan.split("round")[1:]]  # the updates in a round, its outcome, those after
        assert len(rounds) == step["rounds"]
        for k, events_of_round in enumerate(rounds):
            converged = "converged" in events_of_round
            updates = [e for e in events_of_round if e in ("kept", "moved")]
            last = updates[-1] if updates else "kept"
            if k < len(rounds) - 1:
                assert last == "moved" or not converged, (step["index"], k, rounds)
            else:
                assert last == "kept" and converged, (step["index"], k, rounds)


def test_a_single_round_leaves_the_decoupled_planes_of_the_straight_line():
    """With rounds = 1 Fatrop never sees the planes move: the answer is the fixed-plane optimum, not the method's."""
    one = solve(HOLONOMIC, "fatrop", "solver.rounds=1")
    many = solve(HOLONOMIC, "fatrop")
    assert one.objective > many.objective + 0.1


def planner(config, *sets):
    return sephyr.Planner(sephyr.load_config(config, [*sets]))


@pytest.mark.parametrize(
    "config, sets",
    [
        (HOLONOMIC, []),
        (HOLONOMIC, ['formulation.name="coupled"', 'formulation.between_samples="samples"']),
        (HOLONOMIC, ['formulation.name="coupled"']),  # swept: the planes carried to the next stage
        (UR5, []),  # a free final time: lifted to a state per stage
        (UR5, ['formulation.name="coupled"']),
    ],
    ids=["holonomic", "holonomic-coupled", "holonomic-coupled-swept", "ur5-free-time", "ur5-coupled"],
)
def test_the_stagewise_view_is_a_permutation_of_the_nlp(config, sets):
    p = planner(config, *sets)
    nlp = p.ocp.nlp
    view = StagewiseView(nlp, nlp.stages)
    rng = np.random.default_rng(0)
    x = rng.normal(size=nlp.n_variables)
    bounds = {**nlp.bounds(), "x0": x}
    z = view.inputs(bounds)["x0"]
    assert np.array_equal(view.nlp_x(z), x)
    problem, original = view.problem(), casadi_problem(nlp)
    params = rng.normal(size=original["p"].numel())
    g_view = ca.Function("g", [problem["x"], problem["p"]], [problem["g"]])(z, params)
    g_nlp = ca.Function("g", [original["x"], original["p"]], [original["g"]])(x, params)
    assert np.allclose(view.nlp_g(np.asarray(g_view).ravel()), np.asarray(g_nlp).ravel())
    f_view = ca.Function("f", [problem["x"], problem["p"]], [problem["f"]])(z, params)
    f_nlp = ca.Function("f", [original["x"], original["p"]], [original["f"]])(x, params)
    assert float(f_view) == pytest.approx(float(f_nlp))
    assert sum(view.nx) + sum(view.nu) == problem["x"].numel()


def test_fatrop_solves_the_coupled_formulation_in_swept_mode_by_carrying_the_planes():
    """A swept plane constrains the robot at both ends of its interval: a control of stage k, carried to k + 1."""
    p = planner(HOLONOMIC, 'solver.name="fatrop"', 'formulation.name="coupled"')
    view = p.solver.buffered.view
    n_pairs_per_slot = p.engine.shape[2] * (p.engine.layout.dim + 1)  # No planes of (w, b)
    assert view.nx[1] == p.robot.nx + n_pairs_per_slot and view.nx[0] == p.robot.nx
    result = p.solve()
    assert result.success and not result.inter_sample_collision, result.summary()
    reference = solve(HOLONOMIC, "ipopt", 'formulation.name="coupled"')
    assert result.objective == pytest.approx(reference.objective, rel=1e-3)


def test_a_variable_that_ties_two_distant_stages_is_refused_by_name():
    nlp = NLP()
    X = nlp.variable("X", 1, 4)
    U = nlp.variable("U", 1, 3)
    v = nlp.variable("V", 1, 1)
    nlp.constraint("dynamics", X[:, 1:] - X[:, :-1] - U)
    nlp.constraint("tie", ca.vertcat(X[0, 0] + v, X[0, 3] - v), 0.0, ca.inf)
    layout = StageLayout(
        N=3,
        states=[np.array([k]) for k in range(4)],
        controls=[np.array([4 + k]) for k in range(3)],
        gaps=[np.array([k]) for k in range(3)],
        globals=np.zeros(0, dtype=int),
    )
    with pytest.raises(SolverError, match=r"variable 7 \(block 'V'\) appears at stages \[0, 3\]"):
        StagewiseView(nlp, layout)


def test_an_unknown_qp_solver_gets_a_suggestion():
    with pytest.raises(sephyr.ConfigError) as info:
        planner(HOLONOMIC, 'solver.name="sqpmethod"', 'solver.qpsol="qpoasis"')
    assert info.value.key == "solver.qpsol" and info.value.suggestion == "qpoases"


def test_an_unknown_real_time_qp_solver_gets_a_suggestion_naming_its_key():
    with pytest.raises(sephyr.ConfigError) as info:
        planner(HOLONOMIC, 'solver.name="sqpmethod"', 'solver.real_time_qpsol="dapq"')
    assert info.value.key == "solver.real_time_qpsol" and info.value.suggestion == "daqp"


def test_the_real_time_variant_takes_its_own_qp_solver_and_leaves_the_first_plans_options_behind():
    sqpmethod = default_manager().registry("nlp_solver").get("sqpmethod")
    options = {"qpsol": "hpipm", "qpsol_options": {"iter_max": 50}, "real_time_qpsol": "daqp"}
    converged = sqpmethod(**options)
    variant = converged.real_time()
    assert (converged.qpsol, variant.qpsol) == ("hpipm", "daqp")
    assert variant.qpsol_options == {} and variant.casadi_options["max_iter"] == 1 and not variant.calls_back
    assert sqpmethod(qpsol="hpipm").real_time().qpsol == "hpipm"  # empty: the same as qpsol


def test_an_unknown_solver_option_names_itself():
    with pytest.raises(sephyr.ConfigError) as info:
        planner(HOLONOMIC, 'solver.name="sqpmethod"', "solver.options.bogus_option=1")
    assert "bogus_option" in str(info.value)


def test_a_bad_fatrop_option_is_refused_at_build_not_at_every_solve():
    with pytest.raises(sephyr.ConfigError) as info:
        planner(HOLONOMIC, 'solver.name="fatrop"', "solver.options.bogus=1")
    assert info.value.key == "solver.options" and "bogus" in str(info.value) and ".cpp" not in str(info.value)


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod"])
def test_a_solve_reports_its_iterations_to_a_watcher(solver):
    import io

    from sephyr.progress import SolveProgress

    overrides = [] if solver == "ipopt" else ['solver.name="sqpmethod"', "solver.options={}"]
    log, silent = io.StringIO(), io.StringIO()
    reports = []
    config = sephyr.load_config(ROOT / "examples" / "holonomic.toml", overrides)
    planner = sephyr.Planner(config)
    result = planner.solve(progress=reports.append)
    assert [r["iteration"] for r in reports][:3] == [0, 1, 2] and len(reports) >= result.iterations
    assert reports[-1]["infeasibility"] < 1e-6 and abs(reports[-1]["objective"] - result.objective) < 1e-6
    assert planner.solver.watch is None  # the watcher was this solve's only
    planner.solve(progress=SolveProgress(log, after=0.0, every=0.0))
    planner.solve(progress=SolveProgress(silent, after=3600.0))  # a short solve prints nothing
    assert log.getvalue().count("\n") == len(reports) and "infeasibility" in log.getvalue()
    assert silent.getvalue() == ""


def test_each_solver_keeps_its_options_in_a_table_of_its_own():
    """The example keeps Ipopt's options in [solver.ipopt]: one flag switches solver, the others are checked."""
    for name in SOLVERS:
        resolved = sephyr.load_config(HOLONOMIC, [f'solver.name="{name}"'])["solver"]
        assert resolved["name"] == name and "ipopt" not in resolved  # the unchosen tables are left out
        if name == "ipopt":
            assert resolved["options"]["constr_mult_init_max"] == 0.0
        else:
            assert "constr_mult_init_max" not in resolved.get("options", {})
    with pytest.raises(ConfigError, match=r"solver\.fatrop\.bogus.*unknown key"):  # checked though not chosen
        sephyr.load_config(HOLONOMIC, ["solver.fatrop.bogus=1"])
    with pytest.raises(ConfigError, match=r"takes its options from solver\.ipopt") as info:  # one place, not two
        sephyr.load_config(HOLONOMIC, ["solver.options.max_iter=3"])
    assert info.value.key.startswith("solver.options")
    chosen = sephyr.load_config(HOLONOMIC, ['solver.name="sqpmethod"', 'solver.sqpmethod.qpsol="osqp"'])
    assert chosen["solver"]["qpsol"] == "osqp"


def test_rounds_of_a_turning_body_end_once_the_chord_margins_cover_their_plan():
    """A bicycle among ten boxes (seed 10, pair 3), coupled, with Fatrop: every round converged, but each moved
    the chord margins (a live parameter) down by about 8 %, so all rounds ran out (Maximum_Rounds_Exceeded, 566
    iterations in 5 rounds). A round whose plan needs no larger margins than it was solved with is the last: its
    rows kept the clearance its motion between samples asks for, which the certificate confirms."""
    from sephyr.casadi_bridge import NlpsolSolver
    from sephyr.slots import ChordMargins

    sets = ['robot.name="bicycle"', "scenario.obstacles=10", "scenario.seed=10", "scenario.pair=3"]
    sets += ['formulation.name="coupled"', "solver.fatrop.rounds=5"]
    used: list[np.ndarray] = []
    swept: list = []
    solve_once = NlpsolSolver.solve_once

    def logged(self, *args, **kwargs):
        if self.buffered.live is not None:  # the swept solve (samples first: no margins)
            used.append(self.buffered.live().copy())  # the margins this round is about to solve with
            swept[:] = [self.buffered]
        return solve_once(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(NlpsolSolver, "solve_once", logged)
        planner = sephyr.Planner(
            sephyr.load_config(ROOT / "examples" / "unicycle.toml", ['solver.name="fatrop"', *sets])
        )
        result = planner.solve()
    assert result.success, result.summary()  # certified by exact geometry, between samples too
    assert result.solver_stats["rounds"] == len(used) < 5
    final = swept[0].live()  # the margins the last plan asks for
    assert ChordMargins.cover_their_plan(used[-1], final) and not np.array_equal(used[-1], final)
    for before, after in itertools.pairwise(used):  # every earlier round's plan asked for more
        assert not ChordMargins.cover_their_plan(before, after)


def _output(x: np.ndarray, success: bool = True) -> SolverOutput:
    return SolverOutput(x, 0.0, np.zeros(0), success, "Solve_Succeeded" if success else "failed", 1, 0.0)


def test_the_settling_distance_sums_the_steps_left_of_rounds_that_contract():
    """Steps of 8, 4 and 2 mm (ratio 1/2): the steps left add up to 2 mm; steps that do not shrink, or a failed
    round among the last four, give no estimate."""
    along = np.array([1.0, 0.0])
    contracting = [_output(along * x) for x in (0.0, 0.008, 0.012, 0.014)]
    assert settling_distance(contracting) == pytest.approx(0.002)
    assert settling_distance(contracting[1:]) == math.inf  # three rounds: two steps
    uneven = [_output(along * x) for x in (0.0, 0.008, 0.009, 0.0099)]  # ratios 1/8 then 9/10: the worse counts
    assert settling_distance(uneven) == pytest.approx(0.0009 * 0.9 / 0.1)
    growing = [_output(along * x) for x in (0.0, 0.002, 0.006, 0.014)]
    assert settling_distance(growing) == math.inf
    failed = [*contracting[:3], _output(contracting[3].x, success=False)]
    assert settling_distance(failed) == math.inf


def test_rounds_that_run_out_while_settling_are_acceptable():
    """A car among ten boxes with Fatrop and four rounds (seed 20, pair 4; found by running seeds 20-21 with
    rounds capped): the sample-wise plan cuts between samples; the swept solve from it converges in rounds that
    shrink, but run out. Acceptable, its plan is judged by the certificate (and proved clear between samples);
    without the acceptable level it is a failure, and the swept solve from the start that follows costs more
    iterations."""
    sets = ['solver.name="fatrop"', "solver.fatrop.rounds=4", 'robot.name="bicycle"', "scenario.obstacles=10"]
    sets += ["scenario.seed=20", "scenario.pair=4"]
    acceptable = sephyr.solve(sephyr.load_config(ROOT / "examples" / "unicycle.toml", sets))
    strict = sephyr.solve(
        sephyr.load_config(ROOT / "examples" / "unicycle.toml", [*sets, "solver.fatrop.acceptable_round_tolerance=0"])
    )
    assert acceptable.status == "Rounds_To_Acceptable_Level", acceptable.summary()
    assert acceptable.success and acceptable.collision_free
    assert acceptable.finish["then"] == "swept" and "warm_status" not in acceptable.finish  # the warm swept plan
    assert acceptable.proven_clearance >= 0.0  # clear at every instant, by a motion bound
    assert "shrinking steps" in acceptable.reason
    assert acceptable.solver_stats["round_statuses"] == ["Solve_Succeeded"] * 3 + ["Rounds_To_Acceptable_Level"]
    assert strict.finish["warm_status"] == "Maximum_Rounds_Exceeded"  # then swept again, from the start
    assert strict.iterations > acceptable.iterations
