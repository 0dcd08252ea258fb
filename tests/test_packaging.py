"""The package as users install it: a built wheel, installed apart from the checkout, run from
another folder (shipped problems by name, package data through importlib.resources)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site folder holding only the wheel's files, the wheel) - dependencies come from this env."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(ROOT),
                    "-w", str(tmp / "dist")], check=True, cwd=tmp, timeout=300)
    (whl,) = (tmp / "dist").glob("*.whl")
    site = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(whl)],
                   check=True, cwd=tmp, timeout=300)
    return site, whl


def _run(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    # the wheel's copy first on the path, the checkout nowhere: cwd is outside it
    env = dict(os.environ, PYTHONPATH=str(site), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_wheel_carries_the_data_and_the_console_script(installed):
    _, whl = installed
    names = zipfile.ZipFile(whl).namelist()
    assert "pipeline/data/configs/default.yaml" in names
    shipped = sorted(p.name for p in (ROOT / "problems").glob("*.yaml"))
    assert sorted(n.rsplit("/", 1)[1] for n in names if n.startswith("pipeline/data/problems/")
                  and n.endswith(".yaml")) == shipped
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "pipeline = pipeline.cli:main" in zipfile.ZipFile(whl).read(entry).decode()


def test_installed_wheel_lists_and_runs_a_shipped_problem_from_elsewhere(installed, tmp_path):
    site, _ = installed
    where = _run(site, tmp_path, "-c", "import pipeline; print(pipeline.__file__)")
    assert where.returncode == 0 and where.stdout.strip().startswith(str(site)), where
    ver = _run(site, tmp_path, "-m", "pipeline", "--version")
    assert ver.returncode == 0 and ver.stdout.startswith("pipeline "), ver
    listed = _run(site, tmp_path, "-m", "pipeline", "list")
    assert listed.returncode == 0 and "exercise_06" in listed.stdout and "example_387" in listed.stdout
    unknown = _run(site, tmp_path, "-m", "pipeline", "run", "exercise_6", "--out", "out")
    assert unknown.returncode == 2 and "did you mean 'exercise_06'" in unknown.stderr, unknown
    assert not (tmp_path / "out").exists()
    ran = _run(site, tmp_path, "-m", "pipeline", "run", "exercise_06", "--out", "out", "-q")
    assert ran.returncode == 0, ran.stderr
    s = json.loads((tmp_path / "out" / "exercise_06" / "summary.json").read_text())
    from tests.reference import one_link

    # the independent energy-integral solution of exercise 6 (tests/reference/one_link.py)
    assert s["answers"]["T_star"] == pytest.approx(one_link.time_optimal()["T_star"], rel=1e-9)


def test_every_subpackage_is_in_the_wheel(installed):
    _, whl = installed
    names = set(zipfile.ZipFile(whl).namelist())
    subpackages = [p.relative_to(ROOT).as_posix() for p in (ROOT / "pipeline").rglob("__init__.py")]
    assert [p for p in subpackages if p not in names] == [], "add them to [tool.setuptools] packages"
