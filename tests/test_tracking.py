"""Experiment tracking (issue 32): ``reload train --track wandb`` logs the scalars the
run writes to TensorBoard, offline (``WANDB_MODE=offline``: nothing leaves the
machine)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from reload.cli import _register_all, app

TINY_PPO = {"train": {"chunk_steps": 512, "eval_every": 1, "eval_episodes": 4},
            "rejax": {"num_envs": 8, "num_steps": 64, "num_epochs": 1, "num_minibatches": 2,
                      "agent_kwargs": {"hidden_layer_sizes": [16, 16]}}}


def wandb_history(run_file: Path) -> dict[str, list[float]]:
    """The history rows of an offline wandb run file (``run-*.wandb``): a LevelDB-style
    log (after a 7-byte header, 32 KiB blocks of records, each with a 7-byte header:
    crc, length, type) of wandb's ``Record`` protobufs. wandb ships no reader of it in
    Python, so it is read here."""
    from wandb.proto import wandb_internal_pb2 as pb

    b = run_file.read_bytes()
    assert b[:4] == b":W&B"
    pos, block, buf, out = 7, 32768, b"", {}
    while pos + 7 <= len(b):
        left = block - pos % block
        if left < 7:
            pos += left
            continue
        _, n, kind = struct.unpack("<IHB", b[pos:pos + 7])
        pos += 7
        if n == 0 and kind == 0:  # the block's zero padding
            pos += left - 7
            continue
        buf, pos = buf + b[pos:pos + n], pos + n
        if kind in (1, 4):  # a whole record, or a record's last piece
            rec = pb.Record()
            rec.ParseFromString(buf)
            buf = b""
            if rec.WhichOneof("record_type") == "history":
                for item in rec.history.item:
                    key = item.key or "/".join(item.nested_key)
                    out.setdefault(key, []).append(float(item.value_json))
    return out


def tensorboard_scalars(tb_dir: Path) -> dict[str, list[float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir))
    acc.Reload()
    return {tag: [e.value for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_track_wandb_offline_logs_the_tensorboard_scalars(tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    pytest.importorskip("tensorboard")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_DIR", raising=False)
    monkeypatch.chdir(tmp_path)  # wandb writes ./wandb
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY_PPO))
    out = tmp_path / "run"
    _register_all()
    res = CliRunner().invoke(app, ["train", "--algo", "ppo", "--timesteps", "1024", "--config",
                                   str(cfg), "--out", str(out), "--quiet", "--track", "wandb"])
    assert res.exit_code == 0, res.output
    runs = sorted((tmp_path / "wandb").glob("offline-run-*/run-*.wandb"))
    assert len(runs) == 1
    logged = wandb_history(runs[0])
    tb = tensorboard_scalars(out / "tb")
    assert "eval_return/mean" in tb and len(tb["eval_return/mean"]) == 3  # steps 0, 512, 1024
    for tag, values in tb.items():
        assert logged.get(tag) == pytest.approx(values, rel=1e-6), tag


def test_track_refuses_an_unknown_tracker(tmp_path):
    _register_all()
    res = CliRunner().invoke(app, ["train", "--algo", "ppo", "--timesteps", "10", "--out",
                                   str(tmp_path / "r"), "--track", "mlflow"])
    assert res.exit_code == 2
    assert "--track mlflow: one of ['wandb']" in res.output
