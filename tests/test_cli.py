"""The command line: exit codes 0 / 1 / 2, what it prints and writes, and how it fails."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import sephyr
from conftest import ROOT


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


def test_an_abbreviated_flag_is_refused_not_guessed():
    proc = run_cli("study", "studies/smoke.toml", "--out", "/nonexistent/never", "--worker", "2")
    assert proc.returncode == 2 and "unrecognized arguments: --worker 2" in proc.stderr


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("transcription.horizon=12000", "a duration > 0 and <= 3600 s"),
        ('formulation.nmae="coupled"', "did you mean 'name'?"),
    ],
)
def test_first_week_slips_are_named(override, fragment):
    proc = run_cli("check", "examples/holonomic.toml", "--set", override)
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr


def test_a_timing_study_with_as_many_workers_as_cores_is_warned(tmp_path):
    import os

    cores = os.cpu_count() or 1
    study = tmp_path / "study.toml"
    study.write_text(f'base = "{ROOT / "examples" / "holonomic.toml"}"\n[grid]\n"transcription.N" = [8]\n')
    proc = run_cli("study", str(study), "--out", str(tmp_path / "out"), "--workers", str(max(cores, 2)))
    assert proc.returncode == 0 and "wall times are inflated" in proc.stderr, proc.stderr
