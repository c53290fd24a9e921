"""Studies: expansion, stable ids, resumable tables, the coupled baseline, reports."""

from __future__ import annotations

import itertools
import math
import os
import signal
import statistics
import subprocess
import sys
import time

import numpy as np
import pytest
import sephyr
import tomli_w
from conftest import ROOT, scene_config
from sephyr.errors import ConfigError
from sephyr.studies import case_id, load_study, run_study
from sephyr.studies.folder import write_study_files
from sephyr.studies.report import make_report, summarise
from sephyr.studies.table import ROW_FIELDS, ResultsTable

SMOKE = ROOT / "studies" / "smoke.toml"


def tiny_study(**grid) -> dict:
    import tomllib

    base = tomllib.loads((ROOT / "examples" / "holonomic.toml").read_text())
    base["transcription"]["N"] = 12
    return {
        "base": base,
        "grid": grid
        or {
            "scenario.obstacles": [1, 2],
            "scenario.pair": {"range": [0, 3]},
            "formulation.name": ["coupled", "decoupled"],
        },
    }


def test_grid_expansion_and_ids_are_stable():
    study = load_study(SMOKE)
    cases = list(study.cases())
    assert len(cases) == 2 * 1 * 2 * 2
    again = list(load_study(SMOKE).cases())
    assert [c.case_id for c in cases] == [c.case_id for c in again]
    assert len({c.case_id for c in cases}) == len(cases)
    assert cases[0].grid == {
        "scenario.obstacles": 1,
        "scenario.seed": 1,
        "scenario.pair": 1,
        "formulation.name": "coupled",
    }
    assert cases[0].config["scenario"]["obstacles"] == 1 and cases[0].config["formulation"]["name"] == "coupled"
    # the id is the hash of the resolved config, not of its position
    assert cases[0].case_id == case_id(cases[0].config)


def test_variants_cross_the_grid_and_reject_clashes():
    study = load_study(ROOT / "studies" / "paper_table1.toml")
    assert [n for n, _ in study.variants][-1] == "coupled" and len(study.variants) == 8
    first = next(study.cases())
    assert first.variant == "[0, 0.15, 5]" and first.config["filters"]["broad_phase_ls"] == 0.0
    raw = tiny_study()
    raw["variants"] = [{"name": "x", "formulation": {"name": "coupled"}}]
    with pytest.raises(ConfigError, match="also a grid key"):
        load_study(raw)


def test_an_empty_table_in_a_variant_replaces_the_base_table():
    """A variant that switches solvers clears the base's Ipopt options (merging would keep them)."""
    study = load_study(ROOT / "studies" / "solvers.toml")
    cases = {c.variant: c.config for c in study.cases()}
    assert cases["decoupled, fatrop"]["solver"] == {**cases["decoupled, fatrop"]["solver"], "options": {}}
    assert cases["decoupled, ipopt"]["solver"]["options"]["constr_mult_init_max"] == 1000.0


@pytest.mark.parametrize(
    "grid, fragment",
    [
        ({"scenario.pair": {"range": [3, 1]}}, "empty"),
        ({"scenario.pair": []}, "empty list"),
        ({"scenario.pair": [42]}, "scenario.pair"),
        ({"robot.radius": [-1.0]}, "robot.radius"),
    ],
)
def test_bad_grids_name_the_key(grid, fragment):
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        list(load_study(tiny_study(**grid)).cases())


def test_study_runs_writes_table_and_resumes(tmp_path):
    study = load_study(tiny_study())
    table = run_study(study, tmp_path, progress=False)
    assert len(table) == 12
    rows = ResultsTable.read(tmp_path)
    assert {r["case_id"] for r in rows} == {c.case_id for c in study.cases()}
    columns = set(rows[0])
    grid_and_labels = {"case_id", "definition", "formulation", "variant", "error", *study.grid}
    missing = (grid_and_labels | set(ROW_FIELDS)) - columns  # every field a result gives a row, and the grid
    assert not missing, missing
    assert (tmp_path / "study.toml").exists() and (tmp_path / "environment.json").exists()
    with pytest.raises(ConfigError, match="--resume"):
        run_study(study, tmp_path, progress=False)
    again = run_study(study, tmp_path, resume=True, progress=False)  # nothing left to do
    assert len(again) == 12


def test_killed_study_resumes_with_one_row_per_case(tmp_path):
    spec = tiny_study(**{"scenario.obstacles": [1, 2, 3], "scenario.pair": {"range": [0, 6]}})
    path = tmp_path / "study.toml"
    path.write_text(tomli_w.dumps(spec))
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "sephyr.cli",
        "study",
        str(path),
        "--out",
        str(out),
        "--flush-every",
        "4",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    import random

    time.sleep(random.Random(7).uniform(0.0, 1.0))  # at some moment, then once rows are both flushed and journaled
    deadline = time.time() + 120
    while time.time() < deadline:
        journal = out / "results.parquet.journal"
        if (out / "results.parquet").exists() and journal.exists() and journal.read_text().count("\n") >= 7:
            break  # killed with six rows (header line + 6) or more, some flushed to the parquet file
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = ResultsTable.read(out)
    assert 6 <= len(partial) < 18
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = ResultsTable.read(out)
    ids = [r["case_id"] for r in rows]
    assert len(ids) == len(set(ids)) == 18
    assert {r["case_id"] for r in partial} <= set(ids)


def test_parallel_workers_give_the_same_table(tmp_path):
    study = load_study(tiny_study())
    serial = {r["case_id"]: r for r in run_study(study, tmp_path / "a", progress=False).rows}
    parallel = {r["case_id"]: r for r in run_study(study, tmp_path / "b", workers=2, progress=False).rows}
    assert serial.keys() == parallel.keys()
    for key, row in serial.items():
        assert row["iterations"] == parallel[key]["iterations"]
        assert row["objective"] == pytest.approx(parallel[key]["objective"], abs=1e-9)


@pytest.mark.parametrize(
    "between_samples, tolerance",
    [
        ("samples", 1e-7),
        # swept: measured 1.5e-5 (the decoupled fixed point stops where Ipopt's tolerance is met)
        ("swept", 1e-4),
    ],
)
def test_coupled_and_decoupled_reach_the_same_optimum_on_one_obstacle(between_samples, tolerance):
    """With filters that let every nearby plane move, the decoupled fixed point is the coupled optimum.

    (With the paper's 0.15 m broad phase, planes of samples that never come
    within 0.15 m stay where the initial guess put them; on this scene that
    costs 1.5 % — the conservativeness the paper's Table I measures.)
    """
    obstacle = [{"shape": "box", "center": [5.0, 5.2], "size": [1.0, 1.0]}]
    mode = {"between_samples": between_samples}
    warn = {"between_samples": "warn"}  # sample-only optima touch the box between samples
    coupled = sephyr.solve(scene_config(obstacle, formulation={"name": "coupled", **mode}, certify=warn))
    filters = {"broad_phase_ls": 1.0, "broad_phase_qp": 1.0, "trust_region_deg": 0.0}
    decoupled = sephyr.solve(
        scene_config(obstacle, formulation={"name": "decoupled", **mode}, filters=filters, certify=warn)
    )
    assert coupled.success and decoupled.success
    assert decoupled.objective == pytest.approx(coupled.objective, rel=tolerance)
    # swept: samples slide along the box's edge for a change of cost near 1e-5 (measured: 2 cm apart)
    np.testing.assert_allclose(decoupled.trajectory, coupled.trajectory, atol=1e-4 if tolerance < 1e-6 else 0.03)
    paper = sephyr.solve(scene_config(obstacle, formulation={"name": "decoupled", **mode}, certify=warn))
    assert coupled.objective <= paper.objective <= 1.05 * coupled.objective
    assert coupled.n_ls == coupled.hyperplanes["n_ls_init"] > 0 and coupled.n_qp == 0


def test_coupled_ball_norm_is_safe():
    obstacle = [{"shape": "circle", "center": [5.0, 5.2], "radius": 0.6}]
    result = sephyr.solve(scene_config(obstacle, formulation={"name": "coupled", "norm": "ball"}))
    assert result.success and result.min_clearance >= -1e-6


def test_report_numbers_are_recomputed_from_the_table(tmp_path):
    spec = tiny_study(
        **{
            "scenario.obstacles": [1, 6],
            "scenario.pair": {"range": [0, 3]},
            "formulation.name": ["coupled", "decoupled"],
        }
    )
    spec["base"]["formulation"] = {"between_samples": "samples"}  # sample-only planes: the 6-obstacle cases cut
    study = load_study(spec)
    run_study(study, tmp_path, progress=False)
    report = make_report(tmp_path)
    text = report.read_text()
    assert "Table I" in text and "decoupled/coupled median wall" in text
    assert (tmp_path / "wall_time_vs_obstacles.png").exists() and (
        tmp_path / "success_and_iterations_vs_obstacles.png"
    ).exists()
    assert "success_and_iterations_vs_obstacles.png" in text
    rows = ResultsTable.read(tmp_path)
    numbers = summarise(rows, list(study.grid), "coupled")
    dec = next(g for g in numbers["groups"] if g["formulation"] == "decoupled")
    mine = [r for r in rows if r["formulation"] == "decoupled"]
    assert dec["cases"] == 6
    assert dec["mean_n_ls"] == pytest.approx(statistics.fmean(r["n_ls"] for r in mine))
    assert dec["median_iterations"] == pytest.approx(statistics.median(r["iterations"] for r in mine))
    assert dec["median_wall_per_iter_ms"] == pytest.approx(1e3 * statistics.median(r["wall_per_iter_s"] for r in mine))
    base = {
        (r["scenario.obstacles"], r["scenario.pair"]): r["objective"]
        for r in rows
        if r["formulation"] == "coupled" and r["success"]
    }
    opt = [
        100 * (r["objective"] / base[(r["scenario.obstacles"], r["scenario.pair"])] - 1)
        for r in mine
        if r["success"] and (r["scenario.obstacles"], r["scenario.pair"]) in base
    ]
    assert dec["mean_opt_pct"] == pytest.approx(statistics.fmean(opt))
    for entry in numbers["by_obstacles"]:
        m = entry["obstacles"]
        walls = [r["wall_time_s"] for r in mine if r["scenario.obstacles"] == m]
        assert entry["decoupled"]["median_wall_ms"] == pytest.approx(1e3 * statistics.median(walls))
        assert math.isfinite(entry["decoupled"]["wall_ratio_to_baseline"])
    # the markdown shows the same numbers
    assert f"{dec['median_wall_per_iter_ms']:.2f}" in text
    # cuts between samples are counted whether certify failed the case or only warned
    cuts = sum(r["status"] == "inter_sample_collision" for r in mine)
    assert dec["inter_sample_collisions"] == cuts > 0
    assert f"{cuts} ({100 * cuts / len(mine):.1f} %)" in text


def test_cli_study_and_report(tmp_path):
    out = tmp_path / "smoke"
    proc = subprocess.run(
        [sys.executable, "-m", "sephyr.cli", "study", str(SMOKE), "--out", str(out), "--workers", "2"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "8 cases" in proc.stdout and "[8/8]" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "sephyr.cli", "report", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0 and (out / "report.md").exists()
    missing = subprocess.run(
        [sys.executable, "-m", "sephyr.cli", "report", str(tmp_path / "nothing")], capture_output=True, text=True
    )
    assert missing.returncode == 2 and "no results.parquet" in missing.stderr  # bad input


def test_table_survives_a_torn_journal_line_and_duplicates(tmp_path):
    a, b, c = "a" * 16, "b" * 16, "c" * 16
    table = ResultsTable(tmp_path / "results.parquet")
    table.append({"case_id": a, "formulation": "coupled", "objective": 1.0})
    table.flush()
    table.append({"case_id": b, "formulation": "coupled", "objective": 2.0})
    journal = tmp_path / "results.parquet.journal"
    with open(journal, "a") as fh:  # a duplicate, then a torn line
        fh.write(f'{{"case_id": "{a}", "formulation": "coupled", "objective": 1.0}}\n{{"case_id": "{c}", "obj')
    rows = ResultsTable.read(tmp_path)
    assert [r["case_id"] for r in rows] == [a, b]
    again = ResultsTable(tmp_path / "results.parquet")
    again.flush()
    assert again.case_ids() == {a, b}


CRASHING_PLUGIN = """
import os
import signal

from sephyr import hookimpl
from sephyr.plugins.robots.holonomic2d import Holonomic2D


class Crashing(Holonomic2D):
    name = "crashing2d"
    summary = "a holonomic robot that kills its process when its radius is 0.13 (tests)"

    def vertices(self, x):
        if abs(self.radius - 0.13) < 1e-12:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().vertices(x)


@hookimpl
def sephyr_register_robots(register):
    register.add(Crashing)
"""


def test_a_case_that_kills_its_worker_is_a_crashed_row(tmp_path):
    import os

    pkg = tmp_path / "site" / "sephyr_crash_plugin"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(CRASHING_PLUGIN)
    info = tmp_path / "site" / "sephyr_crash_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: sephyr-crash-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[sephyr]\ncrashing2d = sephyr_crash_plugin\n")
    spec = tiny_study(**{"robot.radius": [0.2, 0.13, 0.21, 0.19], "scenario.pair": {"range": [0, 2]}})
    spec["base"]["robot"]["name"] = "crashing2d"
    path = tmp_path / "study.toml"
    path.write_text(tomli_w.dumps(spec))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path / 'site'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, "-m", "sephyr.cli", "study", str(path), "--out", str(out), "--workers", "2", "--no-progress"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    rows = ResultsTable.read(out)
    assert len(rows) == 8 and len({r["case_id"] for r in rows}) == 8
    crashed = [r for r in rows if r["status"] == "crashed"]
    assert len(crashed) == 2 and all(r["robot.radius"] == 0.13 for r in crashed)
    assert all(r["success"] for r in rows if r["robot.radius"] != 0.13)


@pytest.mark.parametrize("name", ["paper_obstacles", "paper_table1", "paper_manipulator"])
def test_paper_studies_keep_the_papers_settings(name):
    """The reproduction does not follow the examples: QP-SVM through ProxQP, Ipopt's own multiplier start."""
    study = load_study(ROOT / "studies" / f"{name}.toml")
    case = next(iter(study.cases()))
    assert case.config["hyperplanes"]["collision_free"]["backend"] == "qp"
    assert case.config["hyperplanes"]["collision_free"]["solver"] == "proxqp"
    assert case.config["solver"]["options"]["constr_mult_init_max"] == 1000.0


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_study_loads_and_its_first_cases_validate(path):
    study = load_study(path)
    cases = list(itertools.islice(study.cases(), 12))
    assert cases and study.n_cases >= len(cases)


def test_a_grid_key_through_a_value_names_the_study_key():
    study = load_study({"base": {"robot": {"name": "holonomic2d", "radius": 0.2}}, "grid": {"robot.radius.x": [1]}})
    with pytest.raises(ConfigError, match=r"robot\.radius: is 0\.2, not a table, so the study key 'robot\.radius\.x'"):
        list(study.cases())


# -- a study folder has one writer, one definition, and loses no row ----------------------------------------
def test_a_second_study_into_a_folder_in_use_is_refused_naming_the_holder(tmp_path):
    from sephyr.studies.folder import folder_lock

    study = load_study(tiny_study())
    with (
        folder_lock(tmp_path),
        pytest.raises(sephyr.ConfigError, match=rf"another sephyr study \(pid {os.getpid()}\)"),
    ):
        run_study(study, tmp_path, progress=False)
    run_study(study, tmp_path, progress=False)  # released: the folder is usable again
    assert len(ResultsTable.read(tmp_path)) == 12


def test_resume_with_another_definition_is_refused_unless_extended_and_never_paired_across(tmp_path):
    run_study(load_study(tiny_study()), tmp_path, progress=False)
    changed = tiny_study()
    changed["base"]["transcription"]["N"] = 10
    with pytest.raises(
        sephyr.ConfigError, match=r"another definition of the study \(changed: base\.transcription\.N\)"
    ):
        run_study(load_study(changed), tmp_path, resume=True, progress=False)
    run_study(load_study(changed), tmp_path, extend=True, progress=False)
    rows = ResultsTable.read(tmp_path)
    assert len(rows) == 24  # both definitions' cases, one row each
    numbers = summarise(rows, ["scenario.obstacles", "scenario.pair", "formulation.name"], "coupled")
    (dec,) = [g for g in numbers["groups"] if g["formulation"] == "decoupled"]
    assert dec["paired"] == 12  # each decoupled case against the coupled case of its own N, not the other's
    assert len({r["definition"] for r in rows}) == 2
    key = lambda r: (r["definition"], r["scenario.obstacles"], r["scenario.pair"])  # noqa: E731
    coupled = {key(r): r["objective"] for r in rows if r["formulation"] == "coupled"}
    mine = [100 * (r["objective"] / coupled[key(r)] - 1) for r in rows if r["formulation"] == "decoupled"]
    assert dec["mean_opt_pct"] == pytest.approx(statistics.fmean(mine))


def test_variants_without_a_baseline_case_pair_with_the_variant_that_has_one():
    """Table I: the decoupled threshold variants against the study's one coupled variant, same scene."""
    rows = [
        {"formulation": "coupled", "variant": "coupled", "scenario.seed": 1, "success": True, "objective": 10.0},
        {"formulation": "coupled", "variant": "coupled", "scenario.seed": 2, "success": True, "objective": 20.0},
        {"formulation": "decoupled", "variant": "[0, 0.15, 5]", "scenario.seed": 1, "success": True, "objective": 11.0},
        {"formulation": "decoupled", "variant": "[0, 0.15, 5]", "scenario.seed": 2, "success": True, "objective": 21.0},
    ]
    (dec,) = [g for g in summarise(rows, ["scenario.seed"], "coupled")["groups"] if g["formulation"] == "decoupled"]
    assert dec["paired"] == 2 and dec["mean_opt_pct"] == pytest.approx(100 * (0.1 + 0.05) / 2)


def test_an_unreadable_table_is_rebuilt_from_the_journal_and_the_report_says_so(tmp_path):
    run_study(load_study(tiny_study()), tmp_path, progress=False, flush_every=5)
    rows = ResultsTable.read(tmp_path)
    (tmp_path / "results.parquet").write_bytes(b"PAR1 this is not a parquet file")
    assert ResultsTable.read(tmp_path) == rows
    text = make_report(tmp_path).read_text()
    assert "rebuilt from its journal" in text
    assert len(ResultsTable.read(tmp_path)) == 12 and (tmp_path / "results.parquet").read_bytes()[:4] == b"PAR1"


def test_resume_runs_crashed_cases_again_and_a_torn_line_loses_no_next_row(tmp_path):
    study = load_study(tiny_study())
    cases = list(study.cases())
    table = ResultsTable(tmp_path / "results.parquet")
    definition = study.fingerprint()
    row = {"case_id": cases[0].case_id, "definition": definition, "formulation": "coupled", "success": False}
    table.append({**row, "status": "crashed"})
    with open(tmp_path / "results.parquet.journal", "a") as fh:
        fh.write('{"case_id": "torn", "obj')  # the process died writing this line
    write_study_files(study, definition, tmp_path, {(definition, c.case_id) for c in cases})
    run_study(study, tmp_path, resume=True, progress=False)
    rows = {r["case_id"]: r for r in ResultsTable.read(tmp_path)}
    assert len(rows) == 12 and rows[cases[0].case_id]["status"] != "crashed"
    assert all(r["status"] != "crashed" for r in rows.values())


def test_a_report_of_a_partial_study_says_so(tmp_path):
    study = load_study(tiny_study())
    definition = study.fingerprint()
    table = ResultsTable(tmp_path / "results.parquet")
    for case in list(study.cases())[:4]:
        table.append(
            {
                "case_id": case.case_id,
                "definition": definition,
                "formulation": case.config["formulation"]["name"],
                "success": False,
                "status": "crashed",
                **case.grid,
                "variant": "default",
            }
        )
    table.flush()
    write_study_files(study, definition, tmp_path, {(definition, c.case_id) for c in study.cases()})
    text = make_report(tmp_path).read_text()
    assert "**Partial study: 4 of its 12 cases.**" in text and "4 cases crashed their worker" in text


def test_cluttered_scenes_cross_the_straight_line_and_keep_the_endpoints_clear():
    from sephyr.plugins.robots.holonomic2d import Holonomic2D
    from sephyr.plugins.scenarios.cluttered_rectangles import ClutteredRectangles
    from sephyr.shapes import Circle, Primitives
    from sephyr.shapes.distance import PolygonEdges, segment_distance_2d

    robot = Holonomic2D()
    for seed in range(5):
        scene = ClutteredRectangles(obstacles=8, crossing=3, seed=seed, pair=seed).build(robot)
        again = ClutteredRectangles(obstacles=8, crossing=3, seed=seed, pair=seed).build(robot)
        assert [o.to_config() for o in scene.obstacles] == [o.to_config() for o in again.obstacles]  # seeded
        obstacles = scene.obstacle_primitives
        line = segment_distance_2d(scene.start[None], scene.goal[None], PolygonEdges(obstacles))
        assert len(scene.obstacles) == 8 and (line < 0).sum() >= 3
        ends = Primitives.from_shapes([Circle(p, robot.radius) for p in (scene.start, scene.goal)])
        assert sephyr.shapes.distance.pairwise(ends, obstacles).min() > 0
    with pytest.raises(sephyr.ConfigError, match="crossing"):
        ClutteredRectangles(obstacles=2, crossing=3)


def test_a_variant_with_when_runs_only_where_it_applies():
    """QP backends concern the decoupled formulation only: the coupled cases are not run once per backend."""
    spec = tiny_study(**{"scenario.pair": {"range": [0, 2]}, "formulation.name": ["coupled", "decoupled"]})
    spec["variants"] = [
        {"name": "coupled", "when": {"formulation.name": "coupled"}},
        *(
            {"name": qp, "when": {"formulation.name": ["decoupled"]}, "hyperplanes": {"collision_free": {"solver": qp}}}
            for qp in ("proxqp", "osqp")
        ),
    ]
    spec["base"]["hyperplanes"]["collision_free"] = {"backend": "qp"}
    study = load_study(spec)
    cases = list(study.cases())
    assert study.n_cases == len(cases) == 2 * (1 + 2)
    assert sorted({(c.grid["formulation.name"], c.variant) for c in cases}) == [
        ("coupled", "coupled"),
        ("decoupled", "osqp"),
        ("decoupled", "proxqp"),
    ]
    again = load_study(study.to_dict())  # study.toml keeps `when`: a resume defines the same cases
    assert again.fingerprint() == study.fingerprint() and [c.case_id for c in again.cases()] == [
        c.case_id for c in cases
    ]
    spec["variants"][1]["when"] = {"hyperplanes.collision_free.solver": "x"}  # a key the variant sets itself
    with pytest.raises(ConfigError, match="is also set by the variant"):
        load_study(spec)


def test_a_report_without_a_coupled_case_says_it_has_nothing_to_pair_with(tmp_path):
    study = load_study(tiny_study(**{"scenario.pair": [0, 1], "formulation.name": ["decoupled"]}))
    run_study(study, tmp_path, progress=False)
    text = make_report(tmp_path).read_text()
    assert "Opt.: no coupled case in this study to pair with" in text and "paired None" not in text
