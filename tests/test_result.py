"""The result of a solve: its contract fields, its summary, and a file that reads back to the same result."""

from __future__ import annotations

import json

import numpy as np
import sephyr
from conftest import ROOT, scene_config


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


def test_a_result_and_a_study_are_arrow_tables_for_dataframe_users(tmp_path):
    from sephyr.studies import load_study, read_results, run_study
    from test_study import tiny_study

    result = sephyr.solve(ROOT / "examples" / "holonomic.toml")
    table = result.to_arrow()
    assert table.column_names == ["time", "x0", "x1", "u0", "u1"] and table.num_rows == len(result.trajectory)
    assert table.column("u0").to_pylist()[:-1] == [u[0] for u in result.controls]
    assert table.column("u0").to_pylist()[-1] is None
    study = load_study(tiny_study(**{"scenario.pair": {"range": [0, 2]}}))
    run_study(study, tmp_path, progress=False)
    rows = read_results(tmp_path)
    assert rows.num_rows == 2 and {"case_id", "success", "scenario.pair", "objective"} <= set(rows.column_names)
