"""The ``report`` stage: ``report.md`` and a self-contained ``report.html`` from the
other stages' outputs, one function per section (:data:`REPORT_SECTIONS`)."""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import platform
import shutil
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from reload import provenance
from reload.fileio import atomic_write_text
from reload.reproduce.thesis import (
    ABLATION_RUNS,
    THESIS,
    THESIS_RUN,
    TRAIN_RUNS,
    available_baselines,
)

BEYOND_SECTION = "Beyond the thesis: walls, solid and unknown targets"
REPORT_SECTIONS = [
    "Summary", "Comparison with the thesis", "Policies", "By number of targets", "Training",
    "Figures", "Where we differ from the thesis", BEYOND_SECTION, "Machine and versions",
    "Stages",
    "Rerun",
]


def _summary(deps: dict[str, Path], stage: str, policy: str) -> dict | None:
    f = deps[stage] / policy / "summary.json"
    return json.loads(f.read_text()) if f.is_file() else None


def _fmt_ci(ci: list[float], nd: int = 1) -> str:
    return f"[{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def training_story(train_dir: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """How a training run went, from its curves and best checkpoint: the mean
    evaluation return (over seeds) at its first and last evaluation, the step of
    its best checkpoint and whether that is the untrained network (step 0: training
    never beat its first evaluation)."""
    import csv

    from reload.ckpt import CheckpointError, read_file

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
    from reload.ckpt import CheckpointError, read_file
    from reload.policies.trained import pretrained_path

    try:
        meta = read_file(pretrained_path())[0]
        return (f"shipped with reload: a {str(meta.get('algo', '?')).upper()} checkpoint of "
                f"step {int(meta.get('step', 0)):,}, not trained by this run")
    except (CheckpointError, OSError, TypeError, ValueError):
        return "shipped with reload, not trained by this run"


@dataclasses.dataclass
class _Run:
    """What the report reads from the other stages: each evaluated policy's summary,
    each stage's ``stage.json``, each training run's meta and story, the runs whose
    best checkpoint is the untrained network, and the name each policy is shown as."""

    deps: dict[str, Path]
    quick_run: bool
    policies: dict[str, dict]
    stage_recs: dict[str, dict]
    train_meta: dict[str, dict]
    stories: dict[str, dict]
    untrained: list[str]
    label: dict[str, str]


def _read_run(deps: dict[str, Path], quick_run: bool) -> _Run:
    policies: dict[str, dict] = {}
    for name in available_baselines():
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
    stories = {s: training_story(deps[f"train-{s}"], train_meta[s]) for s in TRAIN_RUNS}
    untrained = [s for s in TRAIN_RUNS if stories[s]["untrained"] and s in policies]
    # what a policy's name stands for, wherever the report shows it
    label = {name: name for name in policies}
    for s in untrained:
        label[s] = f"{s} (untrained: its best checkpoint is step 0)"
    if "pretrained" in label:
        label["pretrained"] = "pretrained (shipped, not trained by this run)"
    return _Run(deps, quick_run, policies, stage_recs, train_meta, stories, untrained, label)


def _who(s: dict) -> str:
    return ("`pretrained` (" + _shipped_policy() + ")" if s["policy"] == "pretrained"
            else f"`{s['policy']}` (trained by this run)")


def _best_learned(run: _Run) -> tuple[dict | None, dict | None]:
    """The best learned policy's summary (this run's, less any that never beat its
    untrained network, and the shipped checkpoint), and the best trained by this run."""
    policies, untrained = run.policies, run.untrained
    trained_here = [s for s in ("sac", "ppo", "dqn") if s in policies and s not in untrained]
    learned = trained_here + (["pretrained"] if "pretrained" in policies else [])
    best_learned = max((policies[s] for s in learned), key=lambda s: s["mean"], default=None)
    best_here = max((policies[s] for s in trained_here), key=lambda s: s["mean"], default=None)
    return best_learned, best_here


def _summary_section(run: _Run) -> list[str]:
    from reload import __version__

    policies, quick_run = run.policies, run.quick_run
    quick = "--quick " if quick_run else ""
    n_episodes = next(iter(policies.values()))["episodes"] if policies else 0
    lines = [
        "## Summary", "",
        f"Generated {datetime.now(UTC).isoformat(timespec='seconds')} by "
        f"`{' '.join(['reload', 'reproduce'] + quick.split())}` (reload {__version__}). "
        f"Every policy was evaluated on the same {n_episodes} seeded episodes"
        + (" (a quick run: short training, fewer episodes; the thesis used 1000)."
           if quick_run else "."),
        "",
    ]
    best_learned, best_here = _best_learned(run)
    if best_learned is not None:
        lines.append(f"Best learned policy: {_who(best_learned)} at "
                     f"{best_learned['pct_max']:.2f}% of max available.")
        if best_learned is not best_here:
            lines.append(f"Best policy trained by this run: {_who(best_here)} at "
                         f"{best_here['pct_max']:.2f}%." if best_here is not None else
                         "No policy trained by this run beat its untrained network.")
    else:
        lines.append("No learned policy was evaluated.")
    lines.append("")
    for s in run.untrained:
        st = run.stories[s]
        curve = ""
        if "first_return" in st:
            curve = (f" (mean evaluation return {st['first_return']:.1f} at step "
                     f"{st['first_step']:,}, {st['last_return']:.1f} at step "
                     f"{st['last_step']:,})")
        short = (f" A quick run trains for only {st['steps']:,} steps per seed; drop "
                 "`--quick` for a real training run." if quick_run else "")
        lines += [f"**{s} learned nothing in this run**: its training never beat its first "
                  f"evaluation{curve}, so its best checkpoint is the untrained network. "
                  f"Its rows below, labelled \"untrained\", evaluate that network, not a "
                  f"trained {s}.{short}", ""]
    return lines


def _algo_label(run_name: str) -> str:
    """How the report names the algorithm of training run ``run_name`` (its spec's label)."""
    from reload.train.config import ALGORITHMS

    return ALGORITHMS[TRAIN_RUNS[run_name][0]].label


def _ablation_rows(policies: dict[str, dict], untrained: list[str]) -> list[str]:
    """The comparison row of the observation ablation (:data:`ABLATION_RUNS`), if run."""
    rel, ab = (policies.get(n) for n in ABLATION_RUNS)
    if not (rel and ab):
        return []
    verdict = "relative better" if rel["mean"] > ab["mean"] else "absolute better"
    bad = set(ABLATION_RUNS) & set(untrained)
    if bad:
        verdict += (" (untrained networks)" if bad == set(ABLATION_RUNS)
                    else f" ({' and '.join(sorted(bad))} untrained)")
    return [f"| relative vs absolute positions ({_algo_label(ABLATION_RUNS[0])}) | relative "
            f"far better | {rel['mean']:.1f} vs {ab['mean']:.1f}: {verdict} | "
            f"{_fmt_ci(rel['ci95'])} vs {_fmt_ci(ab['ci95'])} | "
            f"{rel['mean'] - ab['mean']:+.1f} |"]


def _comparison_section(run: _Run) -> list[str]:
    policies, untrained, train_meta = run.policies, run.untrained, run.train_meta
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

    # the rows are the thesis's runs, named in reload.reproduce.thesis (data, not parts)
    main = _algo_label(THESIS_RUN)
    policy_rows(THESIS_RUN, f"{main} (ReLOaD), untrained network (training never beat its "
                "first evaluation)" if THESIS_RUN in untrained else f"{main} (ReLOaD)")
    policy_rows("handcrafted", "hand-crafted")
    policy_rows("random", "random")
    for algo, t in THESIS["best_training"].items():
        best = train_meta[algo].get("best_eval_return")
        row(f"best training average reward, {_algo_label(algo)}", f"{t:.0f}",
            f"{best:.1f}" if best is not None else "n/a", "(training evaluations)",
            f"{best - t:+.1f}" if best is not None else "")
    rows += _ablation_rows(policies, untrained)
    hc = policies.get("handcrafted")
    if hc:
        ours = ", ".join(f"{v['in_view_fraction'].get('mean', float('nan')):.2f}"
                         for m, v in sorted(hc["by_num_targets"].items()))
        row("mean fraction of the episode looking at each target, hand-crafted, M = 1..5",
            "about 1/M (1, 0.5, 0.33, 0.25, 0.2)", ours, "", "")
    rel = policies.get(THESIS_RUN)
    if rel:
        # the mean share over a episode's M targets is 1/M by construction (shares sum to 1),
        # so the thesis's figures (below 1/M) are read as medians
        ours = ", ".join(f"{v['observation_share'].get('median', float('nan')):.2f}"
                         for m, v in sorted(rel["by_num_targets"].items()))
        sac = f"{main} (untrained network)" if THESIS_RUN in untrained else main
        row(f"share of observations per target, {sac}, M = 1..5 (median; the mean is 1/M "
            "by construction)", ", ".join(str(x) for x in THESIS["sac_share"]), ours, "", "")
    stage_recs = run.stage_recs
    train_wall = sum(stage_recs[f"train-{s}"]["wall_time_s"] for s in TRAIN_RUNS)
    sac_m = train_meta[THESIS_RUN]
    row("training cost", "4M steps, about 8 h on one RTX 3080",
        f"{main} {sac_m['steps']:,} steps x {len(sac_m['seeds'])} seeds in "
        f"{stage_recs[f'train-{THESIS_RUN}']['wall_time_s'] / 60:.1f} min; all training "
        f"{train_wall / 60:.1f} min on {os.cpu_count()} CPU cores", "", "")
    return ["## Comparison with the thesis", "",
            "| what | thesis (1000 episodes) | ours | our 95% CI | difference |",
            "| --- | --- | --- | --- | --- |",
            *rows, ""]


def _policies_section(run: _Run) -> list[str]:
    table = ["| policy | episodes | mean ± std | 95% CI | IQM | % of max | % of max 95% CI |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, s in run.policies.items():
        table.append(f"| {run.label[name]} | {s['episodes']} | {s['mean']:.1f} ± {s['std']:.1f} "
                     f"| {_fmt_ci(s['ci95'])} | {s['iqm']:.1f} | {s['pct_max']:.2f}% | "
                     f"{_fmt_ci(s['pct_max_ci95'], 2)} |")
    return ["## Policies", "", *table, "",
            "std: the standard deviation over the episodes (ddof=0), as in each "
            "policy's summary.json and in the error bars of fig5_2 and fig5_5.", ""]


def _by_targets_section(run: _Run) -> list[str]:
    table = ["| policy | M=1 | M=2 | M=3 | M=4 | M=5 |", "| --- | --- | --- | --- | --- | --- |"]
    for name, s in run.policies.items():
        cells = [f"{s['by_num_targets'][str(m)]['mean']:.0f} "
                 f"({s['by_num_targets'][str(m)]['pct_max']:.1f}%)"
                 if str(m) in s["by_num_targets"] else "-" for m in range(1, 6)]
        table.append(f"| {run.label[name]} | " + " | ".join(cells) + " |")
    return ["## By number of targets", "", "Mean return (% of max available).", "", *table, ""]


def _training_section(run: _Run) -> list[str]:
    table = ["| run | algo | observation | steps/seed | seeds | best eval return | "
             "env-steps/s | wall time |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in TRAIN_RUNS:
        m = run.train_meta[s]
        name = f"{s} (best checkpoint: step 0, untrained)" if run.stories[s]["untrained"] else s
        table.append(
            f"| {name} | {m['algo']} | {m['observation']} | {m['steps']:,} | {len(m['seeds'])} | "
            f"{m['best_eval_return']:.1f} | {m['env_steps_per_s']:,.0f} | "
            f"{run.stage_recs[f'train-{s}']['wall_time_s'] / 60:.1f} min |")
    return ["## Training", "", *table, ""]


_FIGURE_NOTES = {
    "fig5_2": "*Error bars: 1 s.d. over the episodes (ddof=0), the table's std; a "
              "policy whose best checkpoint is its untrained network is labelled "
              "\"(untrained)\".*",
    "fig5_5": "*Error bars: 1 s.d. over the episodes of each M (ddof=0); \"(untrained)\" "
              "as in fig5_2.*",
    "fig5_8": "*An algorithm labelled \"(untrained)\" never beat its first evaluation: "
              "its best checkpoint, the one evaluated, is the untrained network.*",
}


def _figures_section(run: _Run, tmp: Path) -> tuple[list[str], int, int]:
    """The section, the number of figures shown and of figures skipped; copies each
    figure shown into ``tmp`` (the report links it by bare name)."""
    fig_meta = run.stage_recs["figures"]["meta"]
    fig_dir = run.deps["figures"]
    figs_md, skipped = [], []
    quick_steps = ", ".join(f"{s} {run.train_meta[s]['steps']:,}" for s in TRAIN_RUNS)
    for name, v in fig_meta.items():
        p = fig_dir / v
        if not v.startswith("skipped") and p.suffix == ".png" and p.is_file():
            shutil.copy(p, tmp / p.name)
            figs_md.append(f"### {name}\n\n![{name}]({p.name})\n")
            if name in ("fig5_2", "fig5_5") or (name == "fig5_8" and run.untrained):
                figs_md.append(_FIGURE_NOTES[name] + "\n")
            if run.quick_run and name in ("fig5_1", "fig5_8", "fig5_9"):
                figs_md.append(f"*A quick run: training stopped after a few evaluations "
                               f"({quick_steps} steps per seed), so these curves show that the "
                               "pipeline runs, not how the algorithms learn; the full run "
                               "draws the thesis's curves.*\n")
        else:
            skipped.append(f"- {name}: {v}")
    lines = ["## Figures", "", *figs_md, *(["Skipped:", "", *skipped, ""] if skipped else [])]
    return lines, len(figs_md), len(skipped)


def _differences_section(run: _Run) -> list[str]:
    policies = run.policies
    sac, hand, rnd = THESIS["sac"], THESIS["handcrafted"], THESIS["random"]
    thesis_vs = f"({sac['pct_max']:.2f}% vs {hand['pct_max']:.2f}%)"
    differ = [
        f"- **Random policy.** The thesis reports {rnd['pct_max']:.2f}% of max available for its "
        "random policy; uniform random twists (the policy as its code defines it) score far "
        f"lower here ({policies['random']['pct_max']:.2f}%). docs/semantics.md section 8 "
        "records that the thesis's figure cannot be reproduced from its code."
        if "random" in policies else "",
        "- **Observations sum to 1.** The original split 1 - c instead of 1 - c_noisy among the "
        "false classes; ours are probability vectors, which changes entropies slightly.",
        "- **Training budget.** We train for far fewer steps than the thesis's 4M SAC steps, on "
        f"this machine ({provenance.machine()}), with hyperparameters tuned for this environment "
        "(see docs/training.md); the learning algorithms are rejax's JAX implementations, not "
        "stable-baselines3's.",
        "- **Training reward and inputs.** The packaged configs train on the thesis's reward "
        "paid when it is earned (each change of the per-step reward times the steps it will be "
        "paid for: the same return in every episode) and add fixed functions of the "
        "observation to the network's input (bearings, and resolution near a target); every "
        "evaluation and figure uses the thesis's reward (docs/training.md).",
    ]
    best_learned, _ = _best_learned(run)
    hc = policies.get("handcrafted")
    if best_learned is not None and hc is not None:
        if best_learned["mean"] > hc["mean"]:
            differ.append(f"- **Learned vs hand-crafted.** Our best learned policy, "
                          f"{_who(best_learned)} ({best_learned['pct_max']:.2f}%), beats the "
                          f"hand-crafted one ({hc['pct_max']:.2f}%); the thesis's did not "
                          f"{thesis_vs}.")
        else:
            differ.append(f"- **Learned vs hand-crafted.** In this run the best learned "
                          f"policy, {_who(best_learned)} ({best_learned['pct_max']:.2f}%), does "
                          f"not beat the hand-crafted one ({hc['pct_max']:.2f}%), as in the "
                          f"thesis {thesis_vs}.")
    return ["## Where we differ from the thesis", "", *[d for d in differ if d], ""]


def _beyond_section(run: _Run) -> list[str]:
    from reload.reproduce.beyond import beyond_tables, read_beyond

    d = run.deps.get("beyond")
    res = read_beyond(d) if d is not None else None
    head = [f"## {BEYOND_SECTION}", "",
            "Past the thesis's limits (docs/beyond.md): the same policies with walls, with "
            "targets the robot cannot drive through, and with target positions unknown until "
            "first seen."]
    if res is None:
        return [*head, "", "Not run.", ""]
    meta = run.stage_recs["beyond"]
    return [*head, f" The `beyond` stage took {meta['wall_time_s'] / 60:.1f} min.", "",
            *beyond_tables(res), ""]


def _machine_section() -> list[str]:
    vers = provenance.versions()
    return ["## Machine and versions", "",
            f"- machine: {provenance.machine()}; the load average when each stage finished is "
            "in the stage table (wall times on a shared machine are upper bounds)",
            "- simulator semantics {sim_semantics}, numerics {sim_numerics} (docs/reliability.md: "
            "the same bits on one machine and version; every figure within its 95% CI "
            "elsewhere)".format(**provenance.simulator()),
            f"- python {platform.python_version()}; "
            + ", ".join(f"{k} {v}" for k, v in vers.items()), ""]


def _stages_section(run: _Run) -> list[str]:
    table = ["| stage | key | wall time | finished | load average then |",
             "| --- | --- | --- | --- | --- |"]
    for name, r in run.stage_recs.items():
        load = r.get("load_avg")
        table.append(f"| {name} | `{r['key']}` | {r['wall_time_s']:.1f} s | "
                     f"{r['finished_at']} | "
                     f"{'not recorded' if load is None else f'{load:.2f}'} |")
    return ["## Stages", "", *table, ""]


def _rerun_section(run: _Run) -> list[str]:
    quick = "--quick " if run.quick_run else ""
    return ["## Rerun", "",
            "Rerun everything (finished stages are skipped):", "",
            f"    reload reproduce {quick}--out OUT", "",
            "Rerun one stage (and whatever it needs): delete `OUT/stages/<stage>` or", "",
            *[f"    reload reproduce {quick}--out OUT --stage {n}" for n in run.stage_recs],
            f"    reload reproduce {quick}--out OUT --stage report", ""]


def _html(md: str, tmp: Path) -> str:
    """``md`` as a page that stands alone: the PNGs in ``tmp`` it links are embedded."""
    import markdown

    html_body = markdown.markdown(md, extensions=["tables"])
    for p in tmp.glob("*.png"):
        data = base64.b64encode(p.read_bytes()).decode()
        html_body = html_body.replace(f'src="{p.name}"', f'src="data:image/png;base64,{data}"')
    return ("<!doctype html><html><head><meta charset='utf-8'><title>reload: ReLOaD reproduced"
            "</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;"
            "line-height:1.4}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:3px 8px}img{max-width:100%}code,pre{background:#f4f4f4}</style></head>"
            f"<body>{html_body}</body></html>")


def write_report(tmp: Path, deps: dict[str, Path], work: Path, quick_run: bool
                 ) -> dict[str, Any]:
    """The ``report`` stage's run: ``tmp/report.md``, ``tmp/report.html`` and the
    figures the report shows, from the output directories of the stages in ``deps``
    (every training, evaluation and the figures stage)."""
    run = _read_run(deps, quick_run)
    figures, n_figures, n_skipped = _figures_section(run, tmp)
    md = "\n".join([
        "# ReLOaD Chapter 5, reproduced with `reload`", "",
        *_summary_section(run),
        *_comparison_section(run),
        *_policies_section(run),
        *_by_targets_section(run),
        *_training_section(run),
        *figures,
        *_differences_section(run),
        *_beyond_section(run),
        *_machine_section(),
        *_stages_section(run),
        *_rerun_section(run),
    ])
    atomic_write_text(tmp / "report.md", md + "\n")
    atomic_write_text(tmp / "report.html", _html(md, tmp))
    return {"report": "report.md", "html": "report.html", "figures": n_figures,
            "skipped_figures": n_skipped}
