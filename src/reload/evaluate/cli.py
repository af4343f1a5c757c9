"""``reload evaluate``: compare policies on the same seeded episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table


def summary_tables(evals: dict, console: Console) -> None:
    """Print the headline table and the per-number-of-targets table."""
    t = Table(title="Evaluation (95% bootstrap CIs)")
    for col in ("policy", "episodes", "mean ± std", "95% CI", "IQM", "% of max", "% CI"):
        t.add_column(col, justify="right" if col != "policy" else "left")
    for name, ev in evals.items():
        s = ev.summary
        t.add_row(name, str(s["episodes"]), f"{s['mean']:.1f} ± {s['std']:.1f}",
                  f"[{s['ci95'][0]:.1f}, {s['ci95'][1]:.1f}]", f"{s['iqm']:.1f}",
                  f"{s['pct_max']:.2f}%",
                  f"[{s['pct_max_ci95'][0]:.2f}, {s['pct_max_ci95'][1]:.2f}]")
    console.print(t)
    m_t = Table(title="By number of targets: mean return (% of max available)")
    m_t.add_column("policy")
    ms = sorted({m for ev in evals.values() for m in ev.summary["by_num_targets"]}, key=int)
    for m in ms:
        m_t.add_column(f"M={m}", justify="right")
    for name, ev in evals.items():
        by = ev.summary["by_num_targets"]
        m_t.add_row(name, *[f"{by[m]['mean']:.0f} ({by[m]['pct_max']:.1f}%)" if m in by else "-"
                            for m in ms])
    console.print(m_t)


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    def evaluate_cmd(
        policy: Annotated[list[str], typer.Option(
            "--policy", "-p", metavar="POLICY", help="policy name (random, handcrafted, "
            "planner, oracle, pretrained, pretrained-worlds, search, planner-search) or "
            "checkpoint path; repeat to compare")] = ["handcrafted"],  # noqa: B006
        episodes: Annotated[int, typer.Option(min=1, help="number of episodes")] = 1000,
        seed: Annotated[int, typer.Option(help="seed of the episode set")] = 0,
        env_option: Annotated[list[str] | None, typer.Option(
            "--env-option", "-e", metavar="KEY=VALUE",
            help="SimParams field as KEY=VALUE, or @FILE: a params file "
            "(repeatable)")] = None,
        out: Annotated[Path | None, typer.Option(help="write OUT/<policy>/episodes.csv, "
                                                 "summary.json, paths.npz; an OUT holding "
                                                 "another evaluation (other seed, episodes "
                                                 "or -e, an edited scenario file, another "
                                                 "checkpoint under a policy's name) is "
                                                 "refused unless --overwrite")] = None,
        overwrite: Annotated[bool, typer.Option(help="replace the results of another "
                                                "evaluation in --out instead of refusing")
                             ] = False,
        record_paths: Annotated[int, typer.Option(help="keep the paths of the first K "
                                                  "episodes (for figures)")] = 0,
        quiet: Annotated[bool, typer.Option(help="no progress bar")] = False,
        scenario: Annotated[list[str] | None, typer.Option(
            "--scenario", metavar="SCENARIO",
            help="run a scenario file (or a built-in scenario's name: "
            "cluttered-room, corridor, open-field, two-rooms) instead of random worlds; "
            "repeat to draw one of several per episode (docs/scenarios.md)")] = None,
    ) -> None:
        """Evaluate policies on the same seeded episodes with the thesis's metrics."""
        from reload.cliutil import fail
        from reload.fileio import lock_run_dir

        console = Console(width=max(Console().width, 110))
        if scenario:
            from reload.sim.params import ParamError
            from reload.sim.scenarios import ScenarioError, scenario_options

            try:
                env_option = scenario_options(scenario, env_option)
            except (ScenarioError, ParamError) as e:
                fail(f"--scenario: {e}")
        if out is not None:
            # one writer for the whole directory, comparison.json included
            lock = lock_run_dir(out)
            try:
                lock.acquire()
            except OSError as e:
                fail(str(e))
        try:
            _evaluate_and_report(policy, episodes, seed, env_option, out, quiet,
                                 record_paths, console, overwrite)
        finally:
            if out is not None:
                lock.release()


def _evaluate_and_report(policy, episodes, seed, env_option, out, quiet,
                         record_paths, console, overwrite=False) -> None:
    """Run the evaluation, print its tables and paired comparisons, write comparison.json."""
    from reload.cliutil import fail
    from reload.evaluate import paired_comparison, run_evaluation
    from reload.evaluate.harness import PolicyError

    try:
        evals = run_evaluation(policy, episodes, seed, env_option, out,
                               progress=not quiet, record_paths=record_paths,
                               overwrite=overwrite)
    except (ValueError, PolicyError, FileNotFoundError) as e:
        fail(str(e))
    summary_tables(evals, console)
    names = list(evals)
    comparisons = []
    for other in names[1:]:
        c = paired_comparison(evals[other].results, evals[names[0]].results)
        comparisons.append(c)
        console.print(
            f"paired: {other} - {names[0]} = {c['mean_difference']:+.1f} "
            f"[{c['ci95'][0]:+.1f}, {c['ci95'][1]:+.1f}] per episode, "
            f"{other} better in {100 * c['a_wins']:.0f}% of episodes, "
            f"Wilcoxon p = {c['wilcoxon_p']:.2g}")
    if out is not None:
        from reload import provenance
        from reload.evaluate.io import input_files
        from reload.fileio import atomic_write_json

        first = evals[names[0]].results.params
        atomic_write_json(Path(out) / "comparison.json", {
            "seed": seed, "episodes": episodes, "policies": names,
            "inputs": input_files(first),
            "ran": {n: {f: getattr(evals[n].results.params, f)
                        for f in ("observation", "action", "detector")} for n in names},
            **provenance.simulator(),
            "summaries": {n: evals[n].summary for n in names}, "paired": comparisons})
        console.print(f"results written to {out}/")
