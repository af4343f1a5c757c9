"""``reload reproduce``: regenerate the thesis's Chapter 5 on one CPU.

The pipeline is a list of stages, each with a config and the stages it
depends on::

    train-sac, train-ppo, train-dqn, train-sac-absolute    (K seeds each, vmapped)
    eval-baselines  (random, hand-crafted, planner, oracle on the same episodes)
    eval-sac, eval-ppo, eval-dqn, eval-sac-absolute        (each run's best checkpoint)
    figures         (every figure of chapters 4 and 5)
    report          (report.md and a self-contained report.html; both are copied
                     to OUT/, with the figures report.md links beside it)

Caching: a stage's key is a hash of its config, the package version and its
dependencies' keys. Its output lives in ``OUT/stages/<name>/`` with a
``stage.json`` holding that key; a stage whose ``stage.json`` matches is skipped.
A stage is built in ``OUT/stages/.<name>.tmp`` and renamed into place when it
has finished, so its output is never half-written. Training works in
``OUT/work/<name>-<key>/`` and resumes from its last checkpoint if a run was
killed midway; ``OUT/work/`` is removed once nothing is left in it. Evaluation
stages print a line per policy started, batch finished and 20 s spent, to stderr.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import json
import os
import platform
import shutil
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from reload import provenance
from reload.fileio import atomic_write_json, atomic_write_text, lock_run_dir

# The thesis's numbers (docs/semantics.md section 8).
THESIS = {
    "sac": {"mean": 849.21, "std": 643.68, "pct_max": 51.26},
    "handcrafted": {"mean": 906.98, "std": 637.06, "pct_max": 54.75},
    "random": {"mean": 580.21, "std": 568.24, "pct_max": 35.02},
    "best_training": {"sac": 880.0, "ppo": 440.0, "dqn": 270.0},
    "sac_share": [1.0, 0.5, 0.16, 0.12, 0.08],
}

TRAIN_RUNS = {  # stage suffix -> (algo, observation)
    "sac": ("sac", "relative"),
    "ppo": ("ppo", "relative"),
    "dqn": ("dqn", "relative"),
    "sac-absolute": ("sac", "absolute"),
}

# Timesteps per seed. Full: fits the 60-minute budget on the 2-core reference
# machine with 3 seeds each; quick: the same code path in a few minutes.
FULL = {"timesteps": {"sac": 2_000_000, "ppo": 10_000_000, "dqn": 300_000,
                      "sac-absolute": 500_000},
        "episodes": 1000, "eval_seed": 0, "record_paths": 16}
QUICK = {"timesteps": {"sac": 3_000, "ppo": 30_000, "dqn": 10_000, "sac-absolute": 3_000},
         "episodes": 100, "eval_seed": 0, "record_paths": 16}
BASELINES = ["random", "handcrafted", "planner", "oracle", "pretrained"]

REPORT_SECTIONS = [
    "Summary", "Comparison with the thesis", "Policies", "By number of targets", "Training",
    "Figures", "Where we differ from the thesis", "Machine and versions", "Stages",
    "Rerun",
]


@dataclasses.dataclass
class Stage:
    name: str
    config: dict[str, Any]
    deps: list[str]
    run: Callable[[Path, dict[str, Path], Path], dict[str, Any]]
    key: str = ""


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


class Pipeline:
    def __init__(self, out: Path, stages: list[Stage], log: Callable[[str], None] = print):
        from reload import __version__

        self.out, self.log = out, log
        self.stages = {s.name: s for s in stages}
        for s in stages:  # in dependency order
            s.key = _hash({"config": s.config, "version": __version__,
                           "deps": [self.stages[d].key for d in s.deps]})

    def stage_dir(self, name: str) -> Path:
        return self.out / "stages" / name

    def is_done(self, name: str) -> bool:
        marker = self.stage_dir(name) / "stage.json"
        if not marker.is_file():
            return False
        try:
            return json.loads(marker.read_text()).get("key") == self.stages[name].key
        except (OSError, json.JSONDecodeError):
            return False

    def run(self, only: list[str] | None = None) -> dict[str, dict]:
        """Run the wanted stages (and their dependencies) that are not up to date.
        Holds ``OUT/.reload.lock`` meanwhile: a second live pipeline on the same
        ``OUT`` raises :class:`reload.fileio.RunDirBusy`."""
        with lock_run_dir(self.out):
            return self._run(only)

    def _run(self, only: list[str] | None) -> dict[str, dict]:
        wanted = set(self.stages) if not only else self._with_deps(only)
        records = {}
        for name, st in self.stages.items():
            if name not in wanted:
                continue
            final = self.stage_dir(name)
            if self.is_done(name):
                self.log(f"[{name}] up to date ({st.key}), skipped")
                records[name] = json.loads((final / "stage.json").read_text())
                continue
            self.log(f"[{name}] running ({st.key})")
            tmp = final.parent / f".{name}.tmp"
            if tmp.exists():
                shutil.rmtree(tmp)
            tmp.mkdir(parents=True)
            work = self.out / "work" / f"{name}-{st.key}"
            t0 = time.perf_counter()
            meta = st.run(tmp, {d: self.stage_dir(d) for d in st.deps}, work)
            record = {"name": name, "key": st.key, "config": st.config, "deps": st.deps,
                      "wall_time_s": time.perf_counter() - t0,
                      "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
                      # how busy the machine was: wall times on a shared machine are
                      # upper bounds (1-minute load average when the stage finished)
                      "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                      "meta": meta}
            atomic_write_json(tmp / "stage.json", record)
            if final.exists():
                shutil.rmtree(final)
            os.replace(tmp, final)
            if work.exists():
                shutil.rmtree(work, ignore_errors=True)
            self.log(f"[{name}] done in {record['wall_time_s']:.1f} s")
            records[name] = record
        try:  # training's scratch folder, once every run in it has moved into its stage
            (self.out / "work").rmdir()
        except OSError:  # absent, or a killed run's state waiting to be resumed
            pass
        return records

    def _with_deps(self, names: list[str]) -> set[str]:
        unknown = [n for n in names if n not in self.stages]
        if unknown:
            raise ValueError(f"unknown stage(s) {unknown}; stages: {list(self.stages)}")
        out: set[str] = set()
        todo = list(names)
        while todo:
            n = todo.pop()
            if n not in out:
                out.add(n)
                todo.extend(self.stages[n].deps)
        return out


# ----------------------------------------------------------------- stages ---
def _train_stage(suffix: str, timesteps: int, seeds: int) -> Stage:
    algo, observation = TRAIN_RUNS[suffix]

    def run(tmp: Path, deps: dict[str, Path], work: Path) -> dict[str, Any]:
        from reload.train import train

        resume = (work / "state.ckpt").exists() or any(work.glob("**/state*.ckpt"))
        res = train(algo, timesteps, seeds=seeds, out_dir=work, observation=observation,
                    resume=resume, progress=lambda s: print(f"  [train-{suffix}] {s}",
                                                            file=sys.stderr, flush=True))
        for item in work.iterdir():
            shutil.move(str(item), tmp / item.name)
        meta = res.to_json()
        rel = lambda p: str(Path(p).relative_to(work)) if p else None  # noqa: E731
        meta["best_checkpoint"] = rel(res.best_checkpoint)
        for k in ("run_dir", "curves_csv", "tensorboard_dir"):
            meta[k] = rel(meta[k])
        meta.pop("checkpoints", None)
        meta.pop("best_checkpoints", None)
        return meta

    return Stage(f"train-{suffix}", {"algo": algo, "observation": observation,
                                     "timesteps": timesteps, "seeds": seeds}, [], run)


class _Heartbeat:
    """Progress lines for a long call: ``say(line)`` now, and every ``every`` seconds
    ``line_of(elapsed)`` from a thread until the block ends."""

    def __init__(self, line_of: Callable[[float], str], every: float = 20.0):
        import threading

        self.line_of, self.every = line_of, every
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            _say(self.line_of(time.perf_counter() - self.t0))

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _eval(policies: list, names: list[str], tmp: Path, episodes: int, seed: int,
          record_paths: int, stage: str = "eval") -> dict[str, Any]:
    """Evaluate each policy on the same episodes into ``tmp/<name>/`` (as
    :func:`reload.evaluate.run_evaluation` does), printing progress lines to stderr:
    one when a policy starts, one per finished batch of episodes, one every 20 s in
    between, one with its result."""
    from reload.evaluate import evaluate, save_results, summarize
    from reload.policies import get_policy
    from reload.sim.params import SimParams

    out = {}
    for i, (spec, name) in enumerate(zip(policies, names, strict=True)):
        pol = get_policy(spec)
        pol.name = name
        head = f"  [{stage}] {name} ({i + 1}/{len(names)})"
        _say(f"{head}: evaluating {episodes} episodes")
        t0 = time.perf_counter()

        def batch_done(done, total, head=head, t0=t0):
            if done < total:
                _say(f"{head}: {done}/{total} episodes, {time.perf_counter() - t0:.0f} s")

        with _Heartbeat(lambda dt, head=head: f"{head}: still running, {dt:.0f} s"):
            r = evaluate(pol, episodes, seed, SimParams(), record_paths=record_paths,
                         progress=batch_done)
        s = summarize(r)
        save_results(r, tmp / _safe_name(name), s)
        _say(f"{head}: done in {time.perf_counter() - t0:.1f} s, mean return {s['mean']:.1f} "
             f"({s['pct_max']:.2f}% of max available)")
        out[name] = {"mean": s["mean"], "std": s["std"], "pct_max": s["pct_max"]}
    return out


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _available_baselines() -> list[str]:
    from reload.policies import get_policy
    from reload.train.checkpoint import CheckpointError

    names = []
    for b in BASELINES:
        try:
            get_policy(b)
            names.append(b)
        except (ImportError, AttributeError):
            continue
        except CheckpointError as e:  # a shipped policy this version refuses: say so, go on
            print(f"eval-baselines: leaving out {b!r}: {e}", file=sys.stderr)
    return names


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else "missing"


def _eval_baselines_stage(cfg: dict[str, Any]) -> Stage:
    names = _available_baselines()
    from reload.train.checkpoint import pretrained_path

    # the shipped policy is part of the stage's inputs: a new file reruns the stage
    shipped = _file_digest(pretrained_path())

    def run(tmp, deps, work):
        return _eval(names, names, tmp, cfg["episodes"], cfg["eval_seed"], cfg["record_paths"],
                     stage="eval-baselines")

    return Stage("eval-baselines", {"policies": names, "episodes": cfg["episodes"],
                                    "seed": cfg["eval_seed"], "pretrained": shipped,
                                    "record_paths": cfg["record_paths"]}, [], run)


def _eval_trained_stage(suffix: str, cfg: dict[str, Any]) -> Stage:
    train_name = f"train-{suffix}"

    def run(tmp, deps, work):
        meta = json.loads((deps[train_name] / "stage.json").read_text())["meta"]
        ckpt = deps[train_name] / meta["best_checkpoint"]
        return _eval([str(ckpt)], [suffix], tmp, cfg["episodes"], cfg["eval_seed"],
                     cfg["record_paths"], stage=f"eval-{suffix}")

    return Stage(f"eval-{suffix}", {"episodes": cfg["episodes"], "seed": cfg["eval_seed"],
                                    "record_paths": cfg["record_paths"]}, [train_name], run)


def _figures_stage(deps: list[str]) -> Stage:
    def run(tmp, dep_dirs, work):
        from reload.render.figures import plot_all

        # every dependency lives in OUT/stages/, the tree plot_all searches
        made = plot_all(tmp.parent, tmp)
        out = {}
        for k, v in made.items():
            p = Path(v) if isinstance(v, (str, Path)) else None
            if p is not None and p.is_file() and p.resolve().is_relative_to(tmp.resolve()):
                out[k] = str(p.resolve().relative_to(tmp.resolve()))
            else:
                out[k] = v if str(v).startswith("skipped") else f"skipped: {v}"
        return out

    # format 2: figures of short training runs say so and are scaled to their data
    return Stage("figures", {"figures": "all", "format": 2}, deps, run)


def build_stages(quick: bool, seeds: int) -> list[Stage]:
    cfg = QUICK if quick else FULL
    stages = [_train_stage(s, cfg["timesteps"][s], seeds) for s in TRAIN_RUNS]
    stages.append(_eval_baselines_stage(cfg))
    stages += [_eval_trained_stage(s, cfg) for s in TRAIN_RUNS]
    evals = ["eval-baselines"] + [f"eval-{s}" for s in TRAIN_RUNS]
    trains = [f"train-{s}" for s in TRAIN_RUNS]
    stages.append(_figures_stage(trains + evals))
    # format 2: says which policies are untrained or shipped, figures beside report.md
    stages.append(Stage("report", {"quick": quick, "seeds": seeds, "format": 2,
                                   "sections": REPORT_SECTIONS},
                        trains + evals + ["figures"],
                        lambda tmp, deps, work: _write_report(tmp, deps, work, quick)))
    return stages


# ----------------------------------------------------------------- report ---
def _summary(deps: dict[str, Path], stage: str, policy: str) -> dict | None:
    f = deps[stage] / policy / "summary.json"
    return json.loads(f.read_text()) if f.is_file() else None


def _fmt_ci(ci: list[float], nd: int = 1) -> str:
    return f"[{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def _training_story(train_dir: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """How a training run went, from its curves and best checkpoint: the mean
    evaluation return (over seeds) at its first and last evaluation, the step of
    its best checkpoint and whether that is the untrained network (step 0: training
    never beat its first evaluation)."""
    import csv

    from reload.train.checkpoint import CheckpointError, read_file

    story: dict[str, Any] = {"steps": meta.get("steps")}
    by_step: dict[int, list[float]] = {}
    curves = train_dir / (meta.get("curves_csv") or "curves.csv")
    if curves.is_file():
        with open(curves, newline="") as f:
            for r in csv.DictReader(f):
                by_step.setdefault(int(r["step"]), []).append(float(r["eval_return"]))
    if by_step:
        first, last = min(by_step), max(by_step)
        story.update(first_step=first, first_return=sum(by_step[first]) / len(by_step[first]),
                     last_step=last, last_return=sum(by_step[last]) / len(by_step[last]),
                     evaluations=len(by_step))
    best_step = None
    if meta.get("best_checkpoint"):
        try:
            best_step = int(read_file(train_dir / meta["best_checkpoint"])[0]["step"])
        except (CheckpointError, KeyError, TypeError, ValueError):
            best_step = None
    story["best_step"] = best_step
    story["untrained"] = best_step is not None and best_step == min(by_step, default=0)
    return story


def _shipped_policy() -> str:
    """What the shipped ``pretrained`` checkpoint is, in a few words."""
    from reload.train.checkpoint import CheckpointError, pretrained_path, read_file

    try:
        meta = read_file(pretrained_path())[0]
        return (f"shipped with reload: a {str(meta.get('algo', '?')).upper()} checkpoint of "
                f"step {int(meta.get('step', 0)):,}, not trained by this run")
    except (CheckpointError, OSError, TypeError, ValueError):
        return "shipped with reload, not trained by this run"


def _write_report(tmp: Path, deps: dict[str, Path], work: Path, quick_run: bool
                  ) -> dict[str, Any]:
    import markdown

    from reload import __version__
    from reload.provenance import versions

    policies: dict[str, dict] = {}
    for name in _available_baselines():
        s = _summary(deps, "eval-baselines", name)
        if s:
            policies[name] = s
    for suffix in TRAIN_RUNS:
        s = _summary(deps, f"eval-{suffix}", suffix)
        if s:
            policies[suffix] = s
    stage_recs = {}
    for d, p in deps.items():
        stage_recs[d] = json.loads((p / "stage.json").read_text())
    train_meta = {s: stage_recs[f"train-{s}"]["meta"] for s in TRAIN_RUNS}
    stories = {s: _training_story(deps[f"train-{s}"], train_meta[s]) for s in TRAIN_RUNS}
    untrained = [s for s in TRAIN_RUNS if stories[s]["untrained"] and s in policies]
    # what a policy's name stands for, wherever the report shows it
    label = {name: name for name in policies}
    for s in untrained:
        label[s] = f"{s} (untrained: its best checkpoint is step 0)"
    if "pretrained" in label:
        label["pretrained"] = "pretrained (shipped, not trained by this run)"
    rows = []

    def row(what, thesis, ours, ci, diff):
        rows.append(f"| {what} | {thesis} | {ours} | {ci} | {diff} |")

    def policy_rows(key, label):
        s, t = policies.get(key), THESIS[key]
        if s is None:
            row(label, f"{t['mean']:.2f} ± {t['std']:.2f} ({t['pct_max']:.2f}%)", "not run", "",
                "")
            return
        row(f"{label}: mean return", f"{t['mean']:.2f} ± {t['std']:.2f}",
            f"{s['mean']:.2f} ± {s['std']:.2f}", _fmt_ci(s["ci95"]),
            f"{s['mean'] - t['mean']:+.2f}")
        row(f"{label}: % of max available", f"{t['pct_max']:.2f}%", f"{s['pct_max']:.2f}%",
            _fmt_ci(s["pct_max_ci95"], 2), f"{s['pct_max'] - t['pct_max']:+.2f} pp")

    policy_rows("sac", "SAC (ReLOaD), untrained network (training never beat its first "
                "evaluation)" if "sac" in untrained else "SAC (ReLOaD)")
    policy_rows("handcrafted", "hand-crafted")
    policy_rows("random", "random")
    for algo in ("sac", "ppo", "dqn"):
        best = train_meta[algo].get("best_eval_return")
        t = THESIS["best_training"][algo]
        row(f"best training average reward, {algo.upper()}", f"{t:.0f}",
            f"{best:.1f}" if best is not None else "n/a", "(training evaluations)",
            f"{best - t:+.1f}" if best is not None else "")
    rel, ab = policies.get("sac"), policies.get("sac-absolute")
    if rel and ab:
        verdict = "relative better" if rel["mean"] > ab["mean"] else "absolute better"
        if {"sac", "sac-absolute"} & set(untrained):
            verdict += (" (untrained networks)" if {"sac", "sac-absolute"} <= set(untrained)
                        else f" ({' and '.join(sorted({'sac', 'sac-absolute'} & set(untrained)))}"
                        " untrained)")
        row("relative vs absolute positions (SAC)", "relative far better",
            f"{rel['mean']:.1f} vs {ab['mean']:.1f}: {verdict}",
            f"{_fmt_ci(rel['ci95'])} vs {_fmt_ci(ab['ci95'])}", f"{rel['mean'] - ab['mean']:+.1f}")
    hc = policies.get("handcrafted")
    if hc:
        ours = ", ".join(f"{v['in_view_fraction'].get('mean', float('nan')):.2f}"
                         for m, v in sorted(hc["by_num_targets"].items()))
        row("mean fraction of the episode looking at each target, hand-crafted, M = 1..5",
            "about 1/M (1, 0.5, 0.33, 0.25, 0.2)", ours, "", "")
    if rel:
        # the mean share over a episode's M targets is 1/M by construction (shares sum to 1),
        # so the thesis's figures (below 1/M) are read as medians
        ours = ", ".join(f"{v['observation_share'].get('median', float('nan')):.2f}"
                         for m, v in sorted(rel["by_num_targets"].items()))
        sac = "SAC (untrained network)" if "sac" in untrained else "SAC"
        row(f"share of observations per target, {sac}, M = 1..5 (median; the mean is 1/M "
            "by construction)", ", ".join(str(x) for x in THESIS["sac_share"]), ours, "", "")
    train_wall = sum(stage_recs[f"train-{s}"]["wall_time_s"] for s in TRAIN_RUNS)
    sac_m = train_meta["sac"]
    row("training cost", "4M steps, about 8 h on one RTX 3080",
        f"SAC {sac_m['steps']:,} steps x {len(sac_m['seeds'])} seeds in "
        f"{stage_recs['train-sac']['wall_time_s'] / 60:.1f} min; all training "
        f"{train_wall / 60:.1f} min on {os.cpu_count()} CPU cores", "", "")

    # learned policies: this run's (less any that never beat its untrained network) and
    # the shipped checkpoint; the summary says which is which
    trained_here = [s for s in ("sac", "ppo", "dqn") if s in policies and s not in untrained]
    learned = trained_here + (["pretrained"] if "pretrained" in policies else [])
    best_learned = max((policies[s] for s in learned), key=lambda s: s["mean"], default=None)
    best_here = max((policies[s] for s in trained_here), key=lambda s: s["mean"], default=None)

    def who(s: dict) -> str:
        return ("`pretrained` (" + _shipped_policy() + ")" if s["policy"] == "pretrained"
                else f"`{s['policy']}` (trained by this run)")

    summary = []
    if best_learned is not None:
        summary.append(f"Best learned policy: {who(best_learned)} at "
                       f"{best_learned['pct_max']:.2f}% of max available.")
        if best_learned is not best_here:
            summary.append(f"Best policy trained by this run: {who(best_here)} at "
                           f"{best_here['pct_max']:.2f}%." if best_here is not None else
                           "No policy trained by this run beat its untrained network.")
    else:
        summary.append("No learned policy was evaluated.")
    summary.append("")
    for s in untrained:
        st = stories[s]
        curve = ""
        if "first_return" in st:
            curve = (f" (mean evaluation return {st['first_return']:.1f} at step "
                     f"{st['first_step']:,}, {st['last_return']:.1f} at step "
                     f"{st['last_step']:,})")
        short = (f" A quick run trains for only {st['steps']:,} steps per seed; drop "
                 "`--quick` for a real training run." if quick_run else "")
        summary += [f"**{s} learned nothing in this run**: its training never beat its first "
                    f"evaluation{curve}, so its best checkpoint is the untrained network. "
                    f"Its rows below, labelled \"untrained\", evaluate that network, not a "
                    f"trained {s}.{short}", ""]
    pol_table = ["| policy | episodes | mean ± std | 95% CI | IQM | % of max | % of max 95% CI |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, s in policies.items():
        pol_table.append(f"| {label[name]} | {s['episodes']} | {s['mean']:.1f} ± {s['std']:.1f} | "
                         f"{_fmt_ci(s['ci95'])} | {s['iqm']:.1f} | {s['pct_max']:.2f}% | "
                         f"{_fmt_ci(s['pct_max_ci95'], 2)} |")
    by_m = ["| policy | M=1 | M=2 | M=3 | M=4 | M=5 |", "| --- | --- | --- | --- | --- | --- |"]
    for name, s in policies.items():
        cells = [f"{s['by_num_targets'][str(m)]['mean']:.0f} "
                 f"({s['by_num_targets'][str(m)]['pct_max']:.1f}%)"
                 if str(m) in s["by_num_targets"] else "-" for m in range(1, 6)]
        by_m.append(f"| {label[name]} | " + " | ".join(cells) + " |")
    train_table = ["| run | algo | observation | steps/seed | seeds | best eval return | "
                   "env-steps/s | wall time |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in TRAIN_RUNS:
        m = train_meta[s]
        run = f"{s} (best checkpoint: step 0, untrained)" if stories[s]["untrained"] else s
        train_table.append(
            f"| {run} | {m['algo']} | {m['observation']} | {m['steps']:,} | {len(m['seeds'])} | "
            f"{m['best_eval_return']:.1f} | {m['env_steps_per_s']:,.0f} | "
            f"{stage_recs[f'train-{s}']['wall_time_s'] / 60:.1f} min |")

    fig_meta = stage_recs["figures"]["meta"]
    fig_dir = deps["figures"]
    figs_md, skipped = [], []
    quick_steps = ", ".join(f"{s} {train_meta[s]['steps']:,}" for s in TRAIN_RUNS)
    for name, v in fig_meta.items():
        p = fig_dir / v
        if not v.startswith("skipped") and p.suffix == ".png" and p.is_file():
            shutil.copy(p, tmp / p.name)
            figs_md.append(f"### {name}\n\n![{name}]({p.name})\n")
            if quick_run and name in ("fig5_1", "fig5_8", "fig5_9"):
                figs_md.append(f"*A quick run: training stopped after a few evaluations "
                               f"({quick_steps} steps per seed), so these curves show that the "
                               "pipeline runs, not how the algorithms learn; the full run "
                               "draws the thesis's curves.*\n")
        else:
            skipped.append(f"- {name}: {v}")

    differ = [
        "- **Random policy.** The thesis reports 35.02% of max available for its random policy; "
        "uniform random twists (the policy as its code defines it) score far lower here "
        f"({policies['random']['pct_max']:.2f}%). docs/semantics.md section 8 records that "
        "the thesis's figure cannot be reproduced from its code." if "random" in policies else "",
        "- **Observations sum to 1.** The original split 1 - c instead of 1 - c_noisy among the "
        "false classes; ours are probability vectors, which changes entropies slightly.",
        "- **Training budget.** We train for far fewer steps than the thesis's 4M SAC steps, on "
        "2 CPU cores, with hyperparameters tuned for this environment (see the README); the "
        "learning algorithms are rejax's JAX implementations, not stable-baselines3's.",
        "- **Training reward and inputs.** The packaged configs train on the thesis's reward "
        "paid when it is earned (each change of the per-step reward times the steps it will be "
        "paid for: the same return in every episode) and add fixed functions of the "
        "observation to the network's input (bearings, and resolution near a target); every "
        "evaluation and figure uses the thesis's reward (docs/training.md).",
    ]
    if best_learned is not None and hc is not None:
        if best_learned["mean"] > hc["mean"]:
            differ.append(f"- **Learned vs hand-crafted.** Our best learned policy, "
                          f"{who(best_learned)} ({best_learned['pct_max']:.2f}%), beats the "
                          f"hand-crafted one ({hc['pct_max']:.2f}%); the thesis's did not "
                          "(51.26% vs 54.75%).")
        else:
            differ.append(f"- **Learned vs hand-crafted.** In this run the best learned "
                          f"policy, {who(best_learned)} ({best_learned['pct_max']:.2f}%), does "
                          f"not beat the hand-crafted one ({hc['pct_max']:.2f}%), as in the "
                          "thesis (51.26% vs 54.75%).")
    vers = versions()
    stage_lines = ["| stage | key | wall time | finished | load average then |",
                   "| --- | --- | --- | --- | --- |"]
    for name, r in stage_recs.items():
        load = r.get("load_avg")
        stage_lines.append(f"| {name} | `{r['key']}` | {r['wall_time_s']:.1f} s | "
                           f"{r['finished_at']} | "
                           f"{'not recorded' if load is None else f'{load:.2f}'} |")
    quick = "--quick " if quick_run else ""
    n_episodes = next(iter(policies.values()))["episodes"] if policies else 0
    md = "\n".join([
        "# ReLOaD Chapter 5, reproduced with `reload`", "",
        "## Summary", "",
        f"Generated {datetime.now(UTC).isoformat(timespec='seconds')} by "
        f"`{' '.join(['reload', 'reproduce'] + quick.split())}` (reload {__version__}). "
        f"Every policy was evaluated on the same {n_episodes} seeded episodes"
        + (" (a quick run: short training, fewer episodes; the thesis used 1000)."
           if quick_run else "."),
        "",
        *summary,
        "## Comparison with the thesis", "",
        "| what | thesis (1000 episodes) | ours | our 95% CI | difference |",
        "| --- | --- | --- | --- | --- |",
        *rows, "",
        "## Policies", "", *pol_table, "",
        "## By number of targets", "", "Mean return (% of max available).", "", *by_m, "",
        "## Training", "", *train_table, "",
        "## Figures", "", *figs_md, *(["Skipped:", "", *skipped, ""] if skipped else []),
        "## Where we differ from the thesis", "", *[d for d in differ if d], "",
        "## Machine and versions", "",
        f"- machine: {provenance.machine()}; the load average when each stage finished is in "
        "the stage table (wall times on a shared machine are upper bounds)",
        f"- python {platform.python_version()}; "
        + ", ".join(f"{k} {v}" for k, v in vers.items()), "",
        "## Stages", "", *stage_lines, "",
        "## Rerun", "",
        "Rerun everything (finished stages are skipped):", "",
        f"    reload reproduce {quick}--out OUT", "",
        "Rerun one stage (and whatever it needs): delete `OUT/stages/<stage>` or", "",
        *[f"    reload reproduce {quick}--out OUT --stage {n}" for n in stage_recs] ,
        f"    reload reproduce {quick}--out OUT --stage report", "",
    ])
    atomic_write_text(tmp / "report.md", md + "\n")
    html_body = markdown.markdown(md, extensions=["tables"])
    for p in tmp.glob("*.png"):  # embed the figures: the page stands alone
        data = base64.b64encode(p.read_bytes()).decode()
        html_body = html_body.replace(f'src="{p.name}"', f'src="data:image/png;base64,{data}"')
    html = ("<!doctype html><html><head><meta charset='utf-8'><title>reload: ReLOaD reproduced"
            "</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;"
            "line-height:1.4}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:3px 8px}img{max-width:100%}code,pre{background:#f4f4f4}</style></head>"
            f"<body>{html_body}</body></html>")
    atomic_write_text(tmp / "report.html", html)
    return {"report": "report.md", "html": "report.html", "figures": len(figs_md),
            "skipped_figures": len(skipped)}


def reproduce(out: str | os.PathLike = "results/reproduce", quick: bool = False, seeds: int = 3,
              stages: list[str] | None = None, log: Callable[[str], None] = print) -> Path:
    """Run (or resume) the pipeline; returns the path of ``report.md``."""
    if seeds < 1:
        raise ValueError(f"seeds={seeds}: must be >= 1")
    out = Path(out)
    pipe = Pipeline(out, build_stages(quick, seeds), log=log)
    t0 = time.perf_counter()
    pipe.run(stages)
    report = pipe.stage_dir("report") / "report.md"
    if not stages or "report" in stages:
        # report.md links its figures by bare name: they go beside it here too
        made = pipe.stage_dir("report")
        for f in ["report.md", "report.html", *sorted(p.name for p in made.glob("*.png"))]:
            shutil.copy(made / f, out / f)
        report = out / "report.md"
    log(f"finished in {time.perf_counter() - t0:.1f} s; report: {report}")
    return report


def register(app) -> None:
    import typer

    @app.command("reproduce")
    def reproduce_cmd(
        quick: bool = typer.Option(False, "--quick", help="short training and 100 episodes: "
                                   "the same code path in a few minutes"),
        out: Path = typer.Option(Path("results/reproduce"), help="output directory"),
        seeds: int = typer.Option(3, min=1, help="training seeds per algorithm"),
        stage: list[str] = typer.Option(None, "--stage", help="run only this stage (and what "
                                        "it needs); repeatable"),
    ) -> None:
        """Train, evaluate, plot and report the thesis's Chapter 5 (cached, resumable)."""
        from reload.cliutil import fail

        try:
            report = reproduce(out, quick=quick, seeds=seeds, stages=stage or None)
        except ValueError as e:
            fail(str(e))
        typer.echo(f"report: {report} (and {report.with_suffix('.html')})")
