"""The wheel contains the one import package with its three folders."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

from conftest import ROOT


def test_wheel_contains_sephyr_plugins_and_shapes(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for folder in ("core", "plugins", "shapes"):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = (tmp_path / "dist").glob("sephyr-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in (
        "sephyr/__init__.py",
        "sephyr/hookspecs.py",
        "sephyr/plugins/__init__.py",
        "sephyr/plugins/hyperplanes/lssvm.py",
        "sephyr/plugins/solvers/ipopt.py",
        "sephyr/shapes/__init__.py",
        "sephyr/shapes/distance.py",
    ):
        assert required in names, required
    assert not any(n.startswith(("core/", "plugins/", "shapes/", "tests/")) for n in names)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "[sephyr]" in text and "lssvm = sephyr.plugins.hyperplanes.lssvm" in text
    assert "[console_scripts]" in text and "sephyr = sephyr.cli:main" in text


def test_import_sephyr_from_the_parent_of_a_clone_named_sephyr(tmp_path):
    """The folder holding a clone named `sephyr` must not shadow the install with a namespace package."""
    clone = tmp_path / "sephyr"
    for folder in ("core", "plugins", "shapes"):
        (clone / folder).mkdir(parents=True)
    shutil.copy(ROOT / "pyproject.toml", clone / "pyproject.toml")
    code = "import sephyr, sephyr.plugins, sephyr.shapes; print(sephyr.Planner.__name__, sephyr.shapes.Box.__name__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, (
        "`import sephyr` from the parent of a clone named `sephyr` failed; "
        "install as README says (editable_mode=strict):\n" + proc.stderr
    )
    assert proc.stdout.split() == ["Planner", "Box"]
