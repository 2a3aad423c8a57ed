"""The run folder's ``summary.json``, ``report.md`` and figures, network beside reference."""

from __future__ import annotations

import csv
import shutil
import time
from pathlib import Path
import numpy as np

from protocol.reference import SETTLE_LEVEL, consensus_error, settle_time, simulate, summarize
from protocol.ruleload import module_origin
from protocol.scenario import Scenario
from supervisor.runfolder import figures
from supervisor.runfolder.files import write_json
from supervisor.runfolder.mcap_file import write_mcap
from supervisor.runfolder.reader import SCENARIO_FILE
from supervisor.runfolder.recorder import Recorder
from supervisor.runfolder.result import COLLAPSE_ABOVE, RunResult, common_states, exit_code, sentence


def network_summary(r: RunResult) -> tuple[dict, np.ndarray | None, np.ndarray | None, list]:
    sc, sm = r.scenario, r.summaries
    ids = range(1, sc.N + 1)
    steps = r.event_steps()
    x, e = common_states(sc, sm)
    hs = sum(sm[i]["sent"]["handshake"] for i in sm)
    out = summarize(steps, sc.run.h, x[-1] if x is not None else np.full((sc.N, sc.n), np.nan), hs)
    if x is None:
        out["consensus_error_final"] = None
    rejected: dict[str, int] = {}
    for s in sm.values():
        for reason, count in s["rejected"].items():
            rejected[reason] = rejected.get(reason, 0) + count

    def per(key: str, default=None):
        return [sm[i][key] if i in sm else default for i in ids]

    out.update({
        "messages": int(sum(sm[i]["sent"]["events"] for i in sm)),
        "bytes": [sm[i]["sent"]["event_bytes"] if i in sm else None for i in ids],
        "late_records": per("late"), "stale_records": per("stale"),
        "rejected": rejected, "rejected_per_agent": per("rejected", {}),
        "rejected_at_supervisor": dict(r.rejected_at_supervisor),
        "claims": {"granted": r.claims.get("granted", 0), "refused": dict(r.claims.get("refused", {}))},
        "overruns": per("overruns"), "max_lag_s": per("max_lag"),
        "agents_lost": sorted(r.agents_lost), "steps_done": per("step"),
        "interrupted": r.ending == "interrupted", "final_step": int(x.shape[0] - 1) if x is not None else None,
        "restarts": list(r.restarts),
        "refused": r.ending_detail if r.ending == "refused" else None, "ending": r.ending, "signal": r.signal,
        "ending_detail": r.ending_detail, "exit_code": exit_code(r.ending, r.signal),
        "agent_status": [r.status(i) for i in ids],
        "agent_lifecycle": list(r.lifecycle),
        "router_outages": [{"start": a, "end": b, "seconds": None if b is None else b - a}
                           for a, b in r.outages],
        "clocks": {str(i): c for i, c in sorted(r.clocks.items())},
        "gaps": per("gaps", 0), "refetched": per("refetched", 0),
        "unrecovered": per("unrecovered", 0), "refetch_queries": per("queries", 0),
    })
    return out, x, e, steps


def _copy_rule_module(sc: Scenario, out: Path) -> None:
    """A rule module that lies beside the scenario file goes beside its copy too, where a
    reader of the run folder (replay, compare, etcnet.RunFolder) looks first."""
    origin, folder = module_origin(sc.trigger.rule), sc.trigger.folder
    if origin is None or folder is None or origin.parent != Path(folder):
        return
    if origin.is_dir():
        shutil.copytree(origin, out / origin.name, ignore=shutil.ignore_patterns("__pycache__"),
                        dirs_exist_ok=True)
    else:
        shutil.copyfile(origin, out / origin.name)


def write_outputs(r: RunResult, rec: Recorder) -> dict:
    """Write ``summary.json``, figures, ``report.md`` and ``run.mcap``; return the summary."""
    sc, folder = r.scenario, r.out
    net, x, e, steps = network_summary(r)
    ref, trace = simulate(sc)
    net["reference"] = ref
    net["scale"] = r.scale
    net["run_id"] = r.run_id
    net["scenario"], net["rule"], net["init"] = sc.name, sc.trigger.spec, sc.init
    # the wall instants that put log lines and telemetry on the sim clock (run.mcap, replay)
    net["t0"], net["log_wall0"] = r.t0, r.log_wall0
    complete = x is not None and net["final_step"] == sc.run.steps
    if complete:
        net["events_equal_reference"] = net["events"] == ref["events"]
        net["consensus_error_diff"] = abs(net["consensus_error_final"] - ref["consensus_error_final"])
        net["max_state_diff"] = float(np.abs(x - trace.x).max())
    if x is not None:
        net["settle_level"] = SETTLE_LEVEL
        net["settle_time"] = settle_time(consensus_error(x), sc.run.h)
        ref_error = consensus_error(trace.x)
        net["settle_time_reference"] = settle_time(ref_error, sc.run.h)
        if not complete:
            # a partial run is held against the reference at the same step, not at T
            k = net["final_step"]
            net["reference_at_stop"] = {
                "step": k, "events": [sum(1 for s in steps_i if s <= k) for steps_i in trace.event_steps],
                "consensus_error": float(ref_error[k])}
    write_json(net, folder / "summary.json")
    write_agent_table(net, folder / AGENTS_CSV)
    scenario_copy = folder / SCENARIO_FILE  # what replay and run.mcap re-read
    if not scenario_copy.exists():
        shutil.copyfile(r.scenario_path, scenario_copy)
        _copy_rule_module(sc, folder)
    figs = _figures(sc, folder, x, e, steps, trace) if x is not None else {}
    (folder / "report.md").write_text(_report(sc, net, figs))
    rec.log(f"{_against_reference(net, ref, sc.N > COLLAPSE_ABOVE)}; "
            f"late {sum(v or 0 for v in net['late_records'])}, overruns "
            f"{sum(v or 0 for v in net['overruns'])}, lost {net['agents_lost']}")
    _recording(folder, rec)
    return net


def _against_reference(net: dict, ref: dict, many: bool) -> str:
    """The console's line of events and error beside the reference's (at the stop if partial;
    totals only for many agents: a list of 100 counts is no log line)."""
    at = net.get("reference_at_stop")
    events = (net["events_total"] if many else net["events"])
    if net["consensus_error_final"] is None:
        return f"events {events} (reference {ref['events_total'] if many else ref['events']}); no state reached"
    if at is None:
        return (f"events {events} (reference {ref['events_total'] if many else ref['events']}); "
                f"final consensus error {net['consensus_error_final']} (reference "
                f"{ref['consensus_error_final']:.6e})")
    return (f"events up to step {at['step']} {events} (reference "
            f"{sum(at['events']) if many else at['events']}); consensus error at step {at['step']} "
            f"{net['consensus_error_final']:.6e} (reference {at['consensus_error']:.6e})")


def _error_line(net: dict, ref: dict) -> str:
    at = net.get("reference_at_stop")
    if at is not None:
        return (f"- consensus error at the last step {at['step']} (the run was cut short): network "
                f"{_fmt(net['consensus_error_final'], '.6e')}, reference at that step "
                f"{at['consensus_error']:.6e}; events up to it {net['events_total']}, reference "
                f"{sum(at['events'])}")
    return (f"- final consensus error `||delta(T)||`: network "
            f"{_fmt(net['consensus_error_final'], '.6e')}, reference {ref['consensus_error_final']:.6e}"
            + (f" (difference {net['consensus_error_diff']:.1e})" if "consensus_error_diff" in net else ""))


def _recording(out: Path, rec: Recorder) -> None:
    try:
        began = time.perf_counter()
        path = write_mcap(out)
        rec.log(f"wrote {path.name} ({path.stat().st_size / 1e6:.1f} MB) in "
                f"{time.perf_counter() - began:.1f} s", echo=False)
    except Exception as exc:  # the report is written; a failed recording must not hide it
        rec.log(f"run.mcap not written: {type(exc).__name__}: {exc}")


def _figures(sc, out, x, e, event_steps, trace) -> dict:
    h = sc.run.h
    t = np.arange(x.shape[0]) * h
    tr = sc.trigger
    thr = tr.c0 + tr.c1 * np.exp(-tr.alpha * t)
    steps = [[s for s in st if s < x.shape[0]] for st in event_steps]
    return {
        "states": figures.states(t, x, out / "states.png", "State trajectories (network)", steps),
        "errors": figures.errors(t, e, thr, steps, out / "errors.png",
                                 r"$\|e_i\|$ and threshold (network)"),
        "raster": figures.raster([[s * h for s in st] for st in steps], sc.run.T, out / "raster.png"),
        "consensus": figures.consensus({"network": (t, consensus_error(x)),
                                        "reference": (trace.t, consensus_error(trace.x))},
                                       out / "consensus.png"),
    }


def _fmt(v, spec: str = "") -> str:
    if v is None:
        return "n/a"
    return format(v, spec) if spec else str(v)


AGENTS_CSV = "agents.csv"
AGENT_COLUMNS = ("agent", "events", "reference", "min inter-event (s)", "bytes sent", "late", "gaps",
                 "refetched", "overruns", "rejected", "clock offset (ms)", "status")
# beyond COLLAPSE_ABOVE agents (the dashboard's), the report shows the worst and best SHOWN each
SHOWN = 5


def agent_rows(net: dict) -> list[list[str]]:
    """One row of ``AGENT_COLUMNS`` per agent, as the report and ``agents.csv`` show it."""
    rows = []
    for i in range(len(net["events"])):
        # run folders written before agent_status existed say only lost or ok
        status = (net["agent_status"][i] if "agent_status" in net else
                  "lost" if (i + 1) in net["agents_lost"] else "ok")
        clock = net["clocks"].get(str(i + 1))
        offset = f"{clock['offset'] * 1e3:+.3f} +- {clock['rtt'] * 5e2:.3f}" if clock else "n/a"
        rows.append([str(i + 1), str(net["events"][i]), str(net["reference"]["events"][i]),
                     _fmt(net["min_inter_event"][i], ".2f"), _fmt(net["bytes"][i]),
                     _fmt(net["late_records"][i]), str(net["gaps"][i]), str(net["refetched"][i]),
                     _fmt(net["overruns"][i]),
                     str(sum((net["rejected_per_agent"][i] or {}).values())), offset, status])
    return rows


def worst_first(net: dict) -> list[int]:
    """0-based agents ordered worst first: lost, then the most trouble, then the most events."""
    def key(i: int) -> tuple:
        trouble = sum(v or 0 for v in (net["late_records"][i], net["overruns"][i], net["gaps"][i]))
        trouble += sum((net["rejected_per_agent"][i] or {}).values())
        return (-((i + 1) in net["agents_lost"]), -trouble, -net["events"][i], i)
    return sorted(range(len(net["events"])), key=key)


def write_agent_table(net: dict, path: Path) -> Path:
    """The full per-agent table as CSV (the report collapses it beyond COLLAPSE_ABOVE agents)."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(AGENT_COLUMNS)
        w.writerows(agent_rows(net))
    return path


def _agent_table(net: dict) -> list[str]:
    rows = agent_rows(net)
    lines = ["| " + " | ".join(AGENT_COLUMNS) + " |", "|" + "---|" * len(AGENT_COLUMNS)]
    if len(rows) <= COLLAPSE_ABOVE:
        return lines + ["| " + " | ".join(r) + " |" for r in rows]
    order = worst_first(net)
    skipped = len(rows) - 2 * SHOWN
    gap = [f"{skipped} more"] + [""] * (len(AGENT_COLUMNS) - 1)
    body = [rows[i] for i in order[:SHOWN]] + [gap] + [rows[i] for i in order[-SHOWN:]]
    return ([f"The {SHOWN} worst agents (lost, then most late records, overruns, gaps and "
             f"rejections, then most events) and the {SHOWN} best of {len(rows)}; every agent "
             f"is in [{AGENTS_CSV}]({AGENTS_CSV}).", ""] + lines
            + ["| " + " | ".join(r) + " |" for r in body])


def _report(sc: Scenario, net: dict, figs: dict) -> str:
    ref = net["reference"]
    lines = [f"# etcnet run {net['run_id']}: {sc.name}, rule {sc.trigger.spec}", "",
             f"N = {sc.N} agent processes over Zenoh, h = {sc.run.h} s, T = {sc.run.T} s, "
             f"delay = {sc.run.delay}, scale {net['scale']:g}, init {sc.init}."]
    lines += ["", sentence(net, sc.run.steps)]
    for o in net["router_outages"]:
        lines += ["", f"**Router outage**: {_fmt(o['seconds'], '.2f')} s without a router; records "
                  "published meanwhile were lost and refetched (see gaps and refetched below)."]
    for r in net["restarts"]:
        coast = (f"; it resumed from its checkpoint of step {r['checkpoint_step']} at step "
                 f"{r['resumed_step']}, the plant coasting open loop in between"
                 if r["resumed_step"] is not None else "")
        # an external agent started again by its host (Docker's restart policy) tells no one
        again = ("was started again by its host" if r["restarted_after_s"] is None else
                 f"was started again {r['restarted_after_s']:.3f} s later")
        lines += ["", f"**Restart**: agent {r['agent']} died at sim t = {r['died_sim']:.2f} s, "
                  f"{again}, back (liveliness) "
                  f"after {_fmt(r['back_after_s'], '.3f')} s, first record after "
                  f"{_fmt(r['first_record_after_s'], '.3f')} s{coast}."]
    if net["agents_lost"]:
        lines += ["", f"**Agents lost** (liveliness gone before their summary): {net['agents_lost']}."]
    lines += [""] + _agent_table(net)
    lines += ["", f"- events after t = 0: network {net['events_total']}, reference {ref['events_total']}; "
              f"messages {net['messages']} (t = 0 included), handshake {net['handshake_messages']}",
              _error_line(net, ref),
              f"- rejected messages by reason: {net['rejected'] or 'none'}",
              f"- ids claimed at the join: {net['claims']['granted']} granted, refused by reason: "
              f"{net['claims']['refused'] or 'none'}",
              f"- sequence gaps seen by receivers {sum(net['gaps'])}, refetched "
              f"{sum(net['refetched'])}, never recovered {sum(net['unrecovered'])}",
              f"- events equal to the reference: {net.get('events_equal_reference', 'n/a (incomplete run)')}",
              f"- consensus error below {SETTLE_LEVEL:g} for good from t = "
              f"{_fmt(net.get('settle_time'), '.2f')} s (reference {_fmt(net.get('settle_time_reference'), '.2f')} s)",
              ""]
    names = {"states": "State trajectories", "errors": "Measurement error and threshold",
             "raster": "Event raster", "consensus": "Consensus error, network and reference"}
    lines += [f"![{names[k]}]({p.name})" for k, p in figs.items()]
    return "\n".join(lines) + "\n"
