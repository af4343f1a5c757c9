"""The ``reload`` entry points themselves (issue 18): ``reload --version`` alone,
``python -m reload``."""

from __future__ import annotations

import subprocess
import sys

from typer.testing import CliRunner

import reload
from reload.cli import _register_all, app


def test_version_alone_exits_0_and_prints_the_version():
    _register_all()
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"reload {reload.__version__}"


def test_version_before_a_subcommand_still_works():
    _register_all()
    res = CliRunner().invoke(app, ["--version", "evaluate", "--help"])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"reload {reload.__version__}"


def test_python_dash_m_reload():
    # a real interpreter, as a user runs it: the package's __main__ and its prog name
    res = subprocess.run([sys.executable, "-m", "reload", "--version"], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"reload {reload.__version__}"
    res = subprocess.run([sys.executable, "-m", "reload", "--help"], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "Usage: reload" in res.stdout
    for command in ("evaluate", "train", "play", "record", "reproduce"):
        assert command in res.stdout


def test_cli_keeps_compiled_programs_on_disk_and_results_do_not_change(tmp_path):
    env = dict(__import__("os").environ, RELOAD_JAX_CACHE="1", RELOAD_CACHE_DIR=str(tmp_path))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)  # the suite's own cache (conftest.py)
    outs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        res = subprocess.run([sys.executable, "-m", "reload", "evaluate", "-p", "handcrafted",
                              "--episodes", "8", "--seed", "3", "--out", str(out)],
                             capture_output=True, text=True, timeout=300, env=env)
        assert res.returncode == 0, res.stderr
        outs.append(sorted(out.rglob("*.csv"))[0].read_text())
        assert any((tmp_path / "jax").iterdir())  # the first run wrote the cache
    assert outs[0] == outs[1]  # the second run, from the cache, gives the same episodes
