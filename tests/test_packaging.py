"""The package as installed: version, optional Dask, no unused hard dependencies."""
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import drakevs
from drakevs.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_the_installed_distribution_version():
    assert drakevs.__version__ == metadata.version("drakevs")


def test_pyproject_license_is_an_spdx_string_and_dask_is_an_extra():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "BSD-3-Clause"
    hard = " ".join(project["dependencies"])
    assert "dask" not in hard and "graphviz" not in hard
    assert any(d.startswith("dask[distributed]") for d in project["optional-dependencies"]["dask"])


def test_the_main_commands_import_no_dask():
    code = ("import sys, drakevs.cli, drakevs.sweep, drakevs.compare, drakevs.runner, drakevs.plots; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'graphviz')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_scheduler_without_dask_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "sweep"
    code = main(["sweep", "--tasks", "seed2", "--methods", "ibvs", "--out", str(out),
                 "--scheduler", "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "drakevs[dask]" in err[0] and "--scheduler" in err[0]
    assert not out.exists()
