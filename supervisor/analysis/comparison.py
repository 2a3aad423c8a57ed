"""``etcnet compare RUN_A RUN_B``: two runs side by side, and their consensus errors in one figure."""

from __future__ import annotations

from pathlib import Path

from supervisor.runfolder import figures
from supervisor.runfolder.reader import RunFolder, load_run


def _total(v) -> int | None:
    return None if v is None else sum(x or 0 for x in v)


# (label, how to read it from summary.json, format)
ROWS = (
    ("events after t = 0", lambda s: s["events_total"], "d"),
    ("messages (t = 0 included)", lambda s: s["messages"], "d"),
    ("final consensus error", lambda s: s["consensus_error_final"], ".3e"),
    ("settle time (s)", lambda s: s.get("settle_time"), ".2f"),
    ("late records", lambda s: _total(s["late_records"]), "d"),
    ("overruns", lambda s: _total(s["overruns"]), "d"),
    ("gaps", lambda s: _total(s["gaps"]), "d"),
    ("refetched", lambda s: _total(s["refetched"]), "d"),
    ("rejected", lambda s: sum(s["rejected"].values()), "d"),
    ("agents lost", lambda s: len(s["agents_lost"]), "d"),
    ("reference events", lambda s: s["reference"]["events_total"], "d"),
    ("reference final error", lambda s: s["reference"]["consensus_error_final"], ".3e"),
)


def _cell(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def table(a: RunFolder, b: RunFolder) -> list[str]:
    """Lines of a plain table: metric, A, B, B - A."""
    rows = [("", "A", "B", "B - A")]
    for label, get, spec in ROWS:
        va, vb = get(a.summary), get(b.summary)
        diff = None if va is None or vb is None else vb - va
        rows.append((label, _cell(va, spec), _cell(vb, spec),
                     _cell(diff, "+" + spec if spec != "d" else "+d")))
    if a.scenario.N == b.scenario.N and a.scenario.N <= 20:
        ea, eb = a.summary["events"], b.summary["events"]
        rows.append(("events per agent", str(ea), str(eb), str([y - x for x, y in zip(ea, eb)])))
    widths = [max(len(r[k]) for r in rows) for k in range(4)]
    return ["  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in
                      enumerate(zip(r, widths))) for r in rows]


def compare(path_a: Path, path_b: Path, figure: Path) -> list[str]:
    """The lines of the comparison of two run folders; the overlay of their errors in ``figure``."""
    a, b = load_run(path_a), load_run(path_b)
    lines = [f"{k}: {r.path} ({r.summary['scenario']}, rule {r.summary['rule']}, scale "
             f"{r.summary['scale']:g})" for k, r in (("A", a), ("B", b))]
    lines += table(a, b)
    curves = {f"{k}: {r.path.name}": c for k, r in (("A", a), ("B", b))
              if (c := r.consensus()) is not None}
    if curves:
        lines.append(f"wrote {figures.consensus(curves, figure, 'Consensus error, A and B')}")
    return lines
