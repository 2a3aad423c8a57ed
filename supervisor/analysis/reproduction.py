"""``etcnet reproduce``: the paper's example, every rule, Table 1, figures, report."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path


from protocol.reference import Trace, consensus_error, simulate
from protocol.scenario import Scenario, load
from supervisor.runfolder import figures
from supervisor.analysis.disturbed import disturbed_section
from supervisor.runfolder.files import write_json
from supervisor.view.progress import Advance, progress_bar

# the paper's Table 1, events per agent
PAPER_TABLE = {"ref20 (Zhu et al. 2014)": [25, 12, 19, 12, 12, 11],
               "ref21 (Yang et al. 2016)": [38, 16, 24, 11, 12, 16],
               "this paper": [18, 3, 5, 3, 2, 5]}
C0_FLOOR = 0.005
LONG_T = 200.0
ROUNDING_C0 = 1e-9


@dataclass(frozen=True)
class Variant:
    """One column of the comparison."""

    key: str
    label: str
    rule: str
    init: str = "relay"
    c0: float = 0.0


VARIANTS = (
    Variant("zero-input", "zero-input, c0 = 0 (ref21, Yang et al.)", "zero-input"),
    Variant("zero-input-c0", f"zero-input, c0 = {C0_FLOOR} (Seyboth-style floor; ref20's exact rule "
            "is not available)", "zero-input", c0=C0_FLOOR),
    Variant("predictor-neighbors", "predictor, init neighbors (paper, in-neighbour blocks only)",
            "predictor", init="neighbors"),
    Variant("predictor", "predictor, init relay (paper, exact initial predictor)", "predictor"),
    Variant("predictor-zoh", "predictor-zoh, init relay (ours: sampled-data twin)", "predictor-zoh"),
    Variant("predictor-rebase", "predictor-rebase, init relay (ours: predictor-zoh's model, trigger on "
            "|K e_i| / ||K||, records re-based at each event)", "predictor-rebase"),
    Variant("periodic", "periodic (every step, the ceiling)", "periodic"),
)


def variant_scenario(base: Scenario, v: Variant) -> Scenario:
    return base.with_rule(v.rule).replace(init=v.init, trigger={"c0": v.c0})


def rounding_horizon(base: Scenario, progress: Advance | None = None) -> dict:
    """When the decaying threshold meets floating-point noise under predictor-zoh."""
    zoh = next(v for v in VARIANTS if v.key == "predictor-zoh")
    long = variant_scenario(base, zoh).replace(run={"T": LONG_T})
    summary, trace = simulate(long, progress=progress)
    firsts = [s[0] * long.run.h for s in trace.event_steps if s]
    floor = long.replace(trigger={"c0": ROUNDING_C0})
    floored, ftrace = simulate(floor, progress=progress)
    return {"T": LONG_T, "first_event_t": min(firsts) if firsts else None,
            "events_c0_0": summary["events_total"],
            "max_error_before_first": float(ftrace.error_norm.max()),
            "c0_floor": ROUNDING_C0, "events_with_floor": floored["events_total"]}


def reproduce(out: Path, scenario_path: Path) -> Path:
    """Run every variant, write table, figures and ``report.md`` under ``out``."""
    t_start = time.perf_counter()
    base = load(scenario_path)
    results: dict[str, tuple[dict, Trace]] = {}
    steps = base.run.steps * len(VARIANTS) + 2 * round(LONG_T / base.run.h)
    with progress_bar(steps, "reproduce: every rule, then the long horizon") as advance:
        for v in VARIANTS:
            results[v.key] = simulate(variant_scenario(base, v), progress=advance)
        horizon = rounding_horizon(base, advance)
    out.mkdir(parents=True, exist_ok=True)
    figs = _figures(out, base, results)
    disturbed = disturbed_section(out, base, scenario_path)
    table = {v.key: {"label": v.label, **results[v.key][0]} for v in VARIANTS}
    write_json({"scenario": base.name, "variants": table, "rounding": horizon}, out / "table.json")
    report = out / "report.md"
    report.write_text(_report(base, results, horizon, figs, time.perf_counter() - t_start)
                      + disturbed)
    return report


def _figures(out: Path, base: Scenario, results: dict[str, tuple[dict, Trace]]) -> dict[str, Path]:
    _, tr = results["predictor"]
    h = base.run.h
    return {
        "fig2": figures.states(tr.t, tr.x, out / "fig2_states.png",
                               "State trajectories, predictor rule (paper Fig. 2)"),
        "fig3": figures.errors(tr.t, tr.error_norm, tr.threshold, tr.event_steps, out / "fig3_errors.png",
                               r"$\|e_i\|$ and threshold, predictor rule (paper Fig. 3)"),
        "raster": figures.raster([[s * h for s in e] for e in tr.event_steps], base.run.T,
                                 out / "events_raster.png", "Events of the predictor rule (t = 0 omitted)"),
        "consensus": figures.consensus(
            {v.key: (results[v.key][1].t, consensus_error(results[v.key][1].x)) for v in VARIANTS},
            out / "consensus_error.png"),
    }


def _report(base: Scenario, results: dict, horizon: dict, figs: dict[str, Path], seconds: float) -> str:
    N = base.N
    lines = [f"# The paper's example, reproduced ({base.name})", "",
             f"Scenario `{base.name}`: N = {N}, h = {base.run.h} s, T = {base.run.T} s, delay = "
             f"{base.run.delay} step, c1 = {base.trigger.c1}, alpha = {base.trigger.alpha}, "
             f"disturbance-free. Generated by `etcnet reproduce` in {seconds:.1f} s.", "",
             "## Events per agent (t = 0 omitted) and final consensus error", ""]
    head = ["agent"] + [v.key for v in VARIANTS] + list(PAPER_TABLE)
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for i in range(N):
        row = [str(i + 1)] + [str(results[v.key][0]["events"][i]) for v in VARIANTS]
        row += [str(col[i]) if i < len(col) else "" for col in PAPER_TABLE.values()]
        lines.append("| " + " | ".join(row) + " |")
    tot = ["total"] + [str(results[v.key][0]["events_total"]) for v in VARIANTS]
    tot += [str(sum(c)) for c in PAPER_TABLE.values()]
    lines.append("| " + " | ".join(tot) + " |")
    # no pipes in a table cell: "||delta||" would split the row in every Markdown renderer
    err = ["final ‖δ(T)‖"] + [f"{results[v.key][0]['consensus_error_final']:.2e}" for v in VARIANTS]
    lines.append("| " + " | ".join(err + ["n/a"] * len(PAPER_TABLE)) + " |")
    lines += ["", "Columns:", ""] + [f"- `{v.key}`: {v.label}." for v in VARIANTS]
    lines += [f"- `{k}`: the paper's Table 1 column." for k in PAPER_TABLE]
    pz, pr, nb = (results[k][0] for k in ("predictor-zoh", "predictor", "predictor-neighbors"))
    zi = results["zero-input"][0]
    lines += ["", "## What the paper shows and what we measure", "",
              f"The paper's Table 1 gives {sum(PAPER_TABLE['this paper'])} events for its method against "
              f"{sum(PAPER_TABLE['ref21 (Yang et al. 2016)'])} for ref21 (zero-input). We measure "
              f"{pr['events_total']} for the predictor with an exact initial predictor (relay), "
              f"{nb['events_total']} with in-neighbour blocks only, and {zi['events_total']} for "
              "zero-input: the ordering of the paper holds (predictor < zero-input), the counts do not match.",
              "", "Why they differ:", "",
              "- The paper does not give its horizon, its step or solver, nor how it fills "
              "`thetahat_i(0)` for agents that are not in-neighbours. With in-neighbour blocks only the "
              "predictor is no better than zero-input; with the relay handshake it is far better.",
              "- The paper's predictor models the continuous closed loop, while the agents hold `u_i` over "
              "each step (a digital controller). That mismatch alone makes the events of the `predictor` "
              f"column: `predictor-zoh`, whose model is the sampled-data loop, fires {pz['events_total']} "
              "events after t = 0 and reaches the same consensus as `periodic`, which sends every step.",
              "- The threshold `c1 exp(-alpha t)` decays to 0 with no floor; a longer horizon adds events "
              "to every rule as the error meets it (below).", "",
              "## When the threshold meets rounding noise", "",
              f"With c0 = 0, `predictor-zoh` on this example over T = {horizon['T']:g} s fires its first "
              f"event at t = {horizon['first_event_t']:.2f} s, when `c1 exp(-alpha t)` falls to the "
              "floating-point disagreement between the prediction and the plant (about 1e-13 after a "
              f"minute); over that horizon it fires {horizon['events_c0_0']} events in all. A floor "
              f"c0 = {horizon['c0_floor']:g} removes them: {horizon['events_with_floor']} events over the "
              f"same {horizon['T']:g} s (largest `||e_i||` seen: {horizon['max_error_before_first']:.1e}).",
              "", "## Figures", ""]
    names = {"fig2": "State trajectories (paper Fig. 2)", "fig3": "Measurement error and threshold (Fig. 3)",
             "raster": "Event raster", "consensus": "Consensus error, every rule (log scale)"}
    lines += [f"![{names[k]}]({p.name})" for k, p in figs.items()]
    return "\n".join(lines) + "\n"
