"""Every ``reload`` command turns an expected error (bad input: a missing or corrupt
checkpoint, a bad config, option or path) into one ``error: ...`` line with exit code
2 and no traceback; a bug keeps its traceback."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from reload.cli import _register_all, app
from reload.cliutil import guard


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "empty_dir").mkdir()
    (d / "garbage.ckpt").write_bytes(b"\x00not a checkpoint" * 20)
    (d / "truncated.ckpt").write_bytes(b"")
    (d / "bad.yaml").write_text("lr: [\n")
    (d / "list.yaml").write_text("- 1\n- 2\n")
    (d / "a_file").write_text("x")
    run = d / "run"
    run.mkdir()
    (run / "state.ckpt").write_bytes(b"corrupt")
    return d


def _catalogue(d):
    nx = str(d / "nonexistent.ckpt")
    return {
        "evaluate": [
            ["-p", "/nonexistent.ckpt"],
            ["-p", nx],
            ["-p", str(d / "empty_dir")],
            ["-p", str(d / "garbage.ckpt")],
            ["-p", str(d / "truncated.ckpt")],
            ["-p", "no_such_policy"],
            ["-p", "random", "-e", "world_size=-3"],
            ["-p", "random", "-e", "no_such_field=1"],
            ["-p", "random", "-e", "max_targets=abc"],
            ["-p", "random", "--out", str(d / "a_file")],
        ],
        "train": [
            ["--algo", "ppo", "--timesteps", "10", "--config", str(d / "missing.yaml")],
            ["--algo", "ppo", "--timesteps", "10", "--config", str(d / "bad.yaml")],
            ["--algo", "ppo", "--timesteps", "10", "--config", str(d / "list.yaml")],
            ["--algo", "ppo", "--timesteps", "10", "--config", str(d / "empty_dir")],
            ["--algo", "ppo", "--timesteps", "10", "--resume", "--out", str(d / "run")],
            ["--algo", "ppo-set", "--timesteps", "10", "--world", "solid"],
            ["--algo", "ppo-set", "--timesteps", "10", "--world", "max_targets=3"],
            ["--algo", "ppo", "--timesteps", "10", "--world", "plain"],
            ["--algo", "ppo-set", "--timesteps", "10", "--init", str(d / "garbage.ckpt")],
        ],
        "record": [
            [str(d / "x.avi"), "-p", "random"],
            [str(d / "x.gif"), "-p", nx],
            [str(d / "x.gif"), "-p", str(d / "garbage.ckpt")],
            [str(d / "x.gif"), "-p", "no_such_policy"],
            [str(d / "x.gif"), "-p", "random", "-e", "world_size=-3"],
            [str(d / "x.gif"), "-p", "random", "-e", "noequals"],
            [str(d / "a_file" / "x.gif"), "-p", "random"],
        ],
        "plot": [
            [str(d / "nonexistent_dir")],
            [str(d / "a_file")],
        ],
        "play": [
            ["--keys", "esc", "-e", "no_such_field=1"],
        ],
        "reproduce": [
            ["--stage", "no_such_stage", "--out", str(d / "rep")],
            ["--quick", "--out", str(d / "a_file")],
        ],
    }


def _cases():
    # the catalogue is built from the fixture's directory; here only (command, index)
    from pathlib import Path

    return [(cmd, i) for cmd, rows in _catalogue(Path("/x")).items() for i in range(len(rows))]


@pytest.mark.parametrize(("command", "index"), _cases())
def test_bad_input_is_one_error_line(bad, command, index, monkeypatch):
    monkeypatch.chdir(bad)
    _register_all()
    args = [command, *_catalogue(bad)[command][index]]
    res = CliRunner().invoke(app, args)
    out = res.output
    assert res.exit_code == 2, (args, res.exit_code, out, res.exception)
    assert "Traceback" not in out, (args, out)
    lines = [ln for ln in out.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1, (args, out)
    assert len(errors[0]) > len("error: ") + 10, (args, out)  # it names the problem


def test_checkpoint_errors_name_the_file(bad):
    _register_all()
    res = CliRunner().invoke(app, ["evaluate", "-p", str(bad / "garbage.ckpt")])
    assert res.exit_code == 2 and "garbage.ckpt" in res.output, res.output
    res = CliRunner().invoke(app, ["evaluate", "-p", "/nonexistent.ckpt"])
    assert res.exit_code == 2 and "/nonexistent.ckpt" in res.output, res.output


def test_commands_are_guarded():
    _register_all()
    names = {c.name for c in app.registered_commands}
    assert {"evaluate", "train", "record", "plot", "play", "reproduce"} <= names
    assert all(getattr(c.callback, "_reload_guarded", False) for c in app.registered_commands)


def test_a_bug_keeps_its_traceback():
    @guard
    def buggy():
        raise KeyError("a bug")

    with pytest.raises(KeyError):
        buggy()

    @guard
    def bad_input():
        raise FileNotFoundError(2, "No such file or directory", "/no/where")

    import typer

    with pytest.raises(typer.Exit) as e:
        bad_input()
    assert e.value.exit_code == 2
