"""``etcnet simulate SCENARIO``: the reference simulator, a line or one JSON object, CSV files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from supervisor.cli.choices import add_scenario_choices

LONG_SIMULATION = 50_000  # agent-steps beyond which simulate draws a progress bar


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario")
    add_scenario_choices(p)
    p.add_argument("--out", help="folder for CSV trajectories, errors, events; a folder that "
                   "holds files is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true", help="replace what --out holds")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")


def run(args: argparse.Namespace) -> int:
    from protocol.reference import simulate
    from supervisor.runfolder.files import fresh_folder, write_json, write_trace
    from supervisor.scenarios import scenario_from_args
    from supervisor.view.progress import progress_bar

    sc = scenario_from_args(args.scenario, args.rule, args.init, args.force)
    if args.out:
        fresh_folder(Path(args.out), args.overwrite)  # before the work, as etcnet run does
    # a bar only for long simulations (the paper's example takes a tenth of a second)
    with progress_bar(sc.run.steps, f"simulate {sc.name} (N = {sc.N})",
                      show=sc.N * sc.run.steps >= LONG_SIMULATION) as advance:
        summary, trace = simulate(sc, progress=advance)
    summary = {"scenario": sc.name, "rule": sc.trigger.spec, "init": sc.init, **summary}
    if args.out:
        out = Path(args.out)
        write_trace(trace, out)
        write_json(summary, out / "summary.json")
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{sc.name} [{sc.trigger.spec}, init {sc.init}]: events {summary['events']} "
              f"(total {summary['events_total']}), final consensus error "
              f"{summary['consensus_error_final']:.3e}")
    return 0
