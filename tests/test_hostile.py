"""Hostile and careless input: each is exit code 2 with the key and a clear message, in seconds, never a traceback.

The timeouts are liveness bounds (a hang fails the test), far above what each case takes; they time nothing.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import sephyr
from conftest import ROOT

EXPLICIT = "examples/explicit_shapes.toml"
HOLONOMIC = "examples/holonomic.toml"


def run_cli(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "sephyr.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


def study_file(tmp_path, text: str):
    path = tmp_path / "study.toml"
    path.write_text(f'base = "{ROOT / HOLONOMIC}"\n' + text)
    return path


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["check", EXPLICIT, "--set", "transcription.foo.bar=1"], "transcription.foo (from --set): unknown key"),
        (["check", EXPLICIT, "--set", "scenario.obstacles[2].radius=-5"], "scenario.obstacles[2].radius (from --set)"),
        (["check", EXPLICIT, "--set", "scenario.obstacles[7].radius=1"], "indexes element 7 of 3"),
        (["check", HOLONOMIC, "--set", "transcription.N=40\n[certify]\nrefine=3"], "holds more than one TOML value"),
        (["check", HOLONOMIC, "--set", "scenario.x=" + "[" * 5000 + "]" * 5000], "nested too deeply"),
        (["check", EXPLICIT, "--set", "scenario.start=[1, 2, 3]"], "scenario.start (from --set)"),
        (["check", EXPLICIT, "--set", "solver.ipopt.options.bogus_opt=3"], "No such IPOPT option: bogus_opt"),
        (["check", EXPLICIT, "--set", "robot.radius=1e7"], "robot.radius (from --set)"),
        (["solve", EXPLICIT, "--set", "scenario.start=[1e300, 0.5]"], "scenario.start (from --set): got [1e+300"),
        (
            [
                "check",
                HOLONOMIC,
                "--set",
                "hyperplanes.collision_free={backend='qp', solver='osqp', settings={bogus=1}}",
            ],
            "osqp rejects ['bogus']",
        ),
    ],
)
def test_bad_input_exits_2_with_the_key(args, fragment):
    proc = run_cli(*args)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in proc.stderr


def test_a_3_mb_string_and_a_deeply_nested_file_fail_fast(tmp_path):
    long = tmp_path / "long.toml"
    long.write_text(
        (ROOT / HOLONOMIC).read_text() + f'\n[certify]\nnote = "{"a" * 3_000_000}"\n'
    )  # the error's line lookup was quadratic in the line length (13 s for 40 kB)
    proc = run_cli("check", str(long))
    assert proc.returncode == 2 and "certify.note (line" in proc.stderr and "unknown key" in proc.stderr
    deep = tmp_path / "deep.toml"
    deep.write_text("[robot]\nname = 'holonomic2d'\n[scenario]\nx = " + "[" * 2000 + "]" * 2000 + "\n")
    proc = run_cli("check", str(deep))
    assert proc.returncode == 2 and "nested too deeply" in proc.stderr, proc.stderr


def test_a_10_mb_config_is_refused_before_it_is_parsed(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text((ROOT / EXPLICIT).read_text() + "\n# " + "x" * 10_000_000 + "\n")
    proc = run_cli("check", str(big))
    assert proc.returncode == 2 and "is 10.0 million characters long" in proc.stderr, proc.stderr


def test_too_many_obstacles_are_refused_before_they_are_read(tmp_path):
    many = tmp_path / "many.toml"
    circle = '[[scenario.obstacles]]\nshape = "circle"\ncenter = [5.0, 5.0]\nradius = 0.1\n'
    many.write_text((ROOT / EXPLICIT).read_text().split("[[scenario.obstacles]]")[0] + circle * 20_001)
    proc = run_cli("check", str(many))
    assert proc.returncode == 2 and "20001 obstacles; accepted: at most 20000 a scene" in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('[study]\ncolour = "red"\n[grid]\n"scenario.pair" = [1]\n', "study.colour: unknown key"),
        ('variants = 3\n[grid]\n"scenario.pair" = [1]\n', "variants: got 3"),
        ('[grid]\n"scenario.seed" = { range = [0, 100000000] }\n', "has 100,000,000 values"),
        (
            '[grid]\n"scenario.seed" = { range = [0, 1000] }\n"scenario.pair" = { range = [0, 10] }\n'
            '"scenario.obstacles" = { range = [0, 20] }\n',
            "grid: defines 200,000 cases",
        ),
        ('[grid]\n"scenario.seed" = { range = [0, 10, 0] }\n', "has step 0"),
    ],
)
def test_bad_study_files_exit_2(tmp_path, text, fragment):
    proc = run_cli("study", str(study_file(tmp_path, text)), "--out", str(tmp_path / "out"), "--no-progress")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in proc.stderr


def test_a_base_that_is_not_utf8_exits_2(tmp_path):
    base = tmp_path / "base.toml"
    base.write_bytes(b"[robot]\nname = '\xff\xfe'\n")
    study = tmp_path / "study.toml"
    study.write_text('base = "base.toml"\n[grid]\n"scenario.pair" = [1]\n')
    proc = run_cli("study", str(study), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and "a UTF-8 config file" in proc.stderr, proc.stderr


def test_set_indexes_an_array_element():
    config = sephyr.load_config(ROOT / EXPLICIT, ["scenario.obstacles[2].radius=0.5"])
    assert config["scenario"]["obstacles"][2]["radius"] == 0.5
    assert config["scenario"]["obstacles"][0]["shape"] == "box"  # the other elements are untouched


# -- output files ------------------------------------------------------------------------------------------
def test_out_writes_through_a_fifo_and_a_symlink_and_replaces_neither(tmp_path):
    import os
    import threading

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # stands in for /dev/null and other devices
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_text()))
    reader.start()
    proc = run_cli("solve", HOLONOMIC, "--out", str(fifo), "--quiet")
    reader.join(timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert fifo.is_fifo() and '"success": true' in received[0]
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert run_cli("solve", HOLONOMIC, "--out", str(link), "--quiet").returncode == 0
    assert link.is_symlink() and sephyr.Result.read(target).success
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]


@pytest.mark.parametrize(
    "outputs, fragment",
    [
        (["--out", "{d}/same.png", "--plot", "{d}/same.png"], "--plot: {d}/same.png is also --out"),
        (["--out", "{d}"], "--out: {d} is a folder"),
        (["--out", "{d}/missing/result.json"], "the folder {d}/missing does not exist"),
        (["--plot", "{d}/figure.bmpx"], "matplotlib cannot write .bmpx files"),
        (["--plot", "{d}/figure"], "has no file extension"),
    ],
)
def test_bad_output_paths_exit_2_before_solving(tmp_path, outputs, fragment):
    pytest.importorskip("matplotlib")
    args = [a.format(d=tmp_path) for a in outputs]
    proc = run_cli("solve", HOLONOMIC, *args)
    assert proc.returncode == 2 and fragment.format(d=tmp_path) in proc.stderr, proc.stderr
    assert "success" not in proc.stdout  # nothing was solved


def test_out_onto_the_config_and_an_existing_ipopt_log_are_refused(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text((ROOT / HOLONOMIC).read_text())
    proc = run_cli("solve", str(config), "--out", str(config))
    assert proc.returncode == 2 and "is the config file itself" in proc.stderr
    assert config.read_text() == (ROOT / HOLONOMIC).read_text()
    log = tmp_path / "ipopt.log"
    log.write_text("keep me")
    proc = run_cli("solve", HOLONOMIC, "--set", f'solver.ipopt.options.output_file="{log}"')
    assert proc.returncode == 2 and "Ipopt would truncate it" in proc.stderr and log.read_text() == "keep me"


def test_results_follow_the_umask(tmp_path):
    import os
    import stat

    out = tmp_path / "result.json"
    assert run_cli("solve", HOLONOMIC, "--out", str(out), "--quiet").returncode == 0
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask


def test_a_study_out_that_is_a_file_exits_2(tmp_path):
    study = study_file(tmp_path, '[grid]\n"scenario.pair" = [1]\n')
    blocker = tmp_path / "out"
    blocker.write_text("a file")
    proc = run_cli("study", str(study), "--out", str(blocker))
    assert proc.returncode == 2 and "is a file" in proc.stderr and blocker.read_text() == "a file"


@pytest.fixture(scope="module")
def written_result(tmp_path_factory):
    path = tmp_path_factory.mktemp("result") / "result.json"
    sephyr.solve(str(ROOT / HOLONOMIC)).write(path)
    return path


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"success": "yes"}, "success: got 'yes', not bool"),
        ({"trajectory": "abc"}, "trajectory: got 'abc', not list"),
        ({"trajectory": [["a", 1.0]]}, "trajectory: is not an array of numbers"),
        ({"iterations": True}, "iterations: got True, not int"),
        ({"collision_free": False}, "success: true, but the certificate finds the samples in collision"),
        ({"status": "collision"}, "success: true with status 'collision'"),
        ({"inter_sample_collision": True}, "success: true, but the certificate finds a collision between samples"),
        ({"config": []}, "config: got [], not dict"),
    ],
)
def test_result_read_refuses_forged_or_damaged_files(written_result, tmp_path, change, fragment):
    import json

    data = json.loads(written_result.read_text())
    assert sephyr.Result.read(written_result).success
    forged = tmp_path / "forged.json"
    forged.write_text(json.dumps({**data, **change}))
    with pytest.raises(sephyr.ResultError) as info:
        sephyr.Result.read(forged)
    assert fragment in str(info.value) and str(forged) in str(info.value)


@pytest.mark.parametrize(
    ("text", "fragment"), [("[" * 100_000, "is not JSON"), ("[1, 2]", "holds list"), ('{"success": true}', "missing")]
)
def test_result_read_refuses_what_is_not_a_result(tmp_path, text, fragment):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(sephyr.ResultError, match=fragment):
        sephyr.Result.read(path)


def test_a_velocity_of_booleans_is_refused(tmp_path):
    config = tmp_path / "moving.toml"
    config.write_text(
        '[robot]\nname = "holonomic2d"\nradius = 0.1\n'
        '[scenario]\nname = "explicit"\nstart = [0.0, 0.0]\ngoal = [4.0, 0.0]\nobstacles = [{ shape = "circle", '
        "center = [2.0, 1.0], radius = 0.3, velocity = [true, false] }]\n"
        "[transcription]\nN = 10\nhorizon = 5.0\n"
    )
    proc = run_cli("check", str(config))
    assert proc.returncode == 2 and "scenario.obstacles[0].velocity (line 8): got [True, False]" in proc.stderr


def test_a_full_disk_is_said_in_words_and_the_old_file_is_intact(tmp_path):
    """``ulimit -f`` stands in for a full disk: the write fails with EFBIG as it would with ENOSPC."""
    import resource

    out = tmp_path / "result.json"
    out.write_text('{"old": true}')

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    proc = subprocess.run(
        [sys.executable, "-m", "sephyr.cli", "solve", HOLONOMIC, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        preexec_fn=small_files,
    )
    assert proc.returncode == 1 and "internal error" not in proc.stderr
    assert f"no room left writing {out}: File too large" in proc.stderr
    assert out.read_text() == '{"old": true}' and list(tmp_path.iterdir()) == [out]  # no temporary file left


def test_a_bad_qp_option_of_sqpmethod_is_blamed_on_qpsol_options():
    args = ["check", HOLONOMIC, "--set", 'solver.name="sqpmethod"', "--set", "solver.options={}"]
    proc = run_cli(*args, "--set", "solver.qpsol_options={bogus=1}")
    assert proc.returncode == 2 and "solver.qpsol_options (from --set): sqpmethod rejected" in proc.stderr
    proc = run_cli(*args[:-2], "--set", "solver.options={bogus=1}")
    assert proc.returncode == 2 and "solver.options (from --set): sqpmethod rejected" in proc.stderr


def test_a_qp_solver_that_refuses_the_structure_is_blamed_on_qpsol_not_on_options():
    args = ["check", HOLONOMIC, "--set", 'solver.name="sqpmethod"', "--set", 'solver.sqpmethod.qpsol="hpipm"']
    proc = run_cli(*args, "--set", 'formulation.name="coupled"')
    assert proc.returncode == 2 and "solver.sqpmethod.qpsol (from --set)" in proc.stderr and "HPIPM" in proc.stderr
    assert "solver.options" not in proc.stderr
    accepted = proc.stderr.split("accepted:")[1]
    assert "another QP solver" in accepted and "'hpipm'" not in accepted and " hpipm" not in accepted


def test_a_bad_option_in_the_plugins_own_table_names_that_table_and_its_line(tmp_path):
    """A plugin sees its options flat (solver.qpsol); the error names the key as written: in the chosen plugin's
    own table, at its line in the file, or as --set wrote it."""
    text = (ROOT / HOLONOMIC).read_text() + '\n[solver.sqpmethod]\nqpsol = "bogus"\n'
    config = tmp_path / "sqp.toml"
    config.write_text(text)
    line = text.splitlines().index('qpsol = "bogus"') + 1
    proc = run_cli("check", str(config), "--set", 'solver.name="sqpmethod"')
    assert proc.returncode == 2 and f"solver.sqpmethod.qpsol (line {line}): 'bogus'" in proc.stderr
    proc = run_cli("check", HOLONOMIC, "--set", 'solver.name="sqpmethod"', "--set", 'solver.sqpmethod.qpsol="bogus"')
    assert proc.returncode == 2 and "solver.sqpmethod.qpsol (from --set): 'bogus'" in proc.stderr
