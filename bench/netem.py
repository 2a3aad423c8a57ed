"""What delay and loss do: the paper's example across four namespaces at scale 1.

Usage (root): python bench/netem.py [--out docs/netem] [--scale 1]

Each condition builds the four hosts of tests/test_multihost.py (router, agents 1-3,
agents 4-6, supervisor), adds a one-way delay (a TCP proxy in front of the router holding
D/2 each way, so agent to agent is D) or loss (nftables in the router's namespace dropping
a fraction of the TCP packets in and out), runs ``scenarios/paper.toml`` and keeps the
run's summary and report. It prints and writes the table docs/faults-and-security.md carries.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from devkit.netns import Namespaces, run_across  # noqa: E402

CONDITIONS = [("none", 0, 0.0), ("delay 2 ms", 2, 0.0), ("delay 10 ms", 10, 0.0),
              ("delay 50 ms", 50, 0.0), ("loss 1%", 0, 0.01), ("loss 5%", 0, 0.05),
              ("delay 50 ms + loss 5%", 50, 0.05)]


def one(name: str, delay_ms: float, loss: float, scale: float, out: Path) -> dict:
    bed = Namespaces()
    try:
        bed.up()
        run = "netem" + "".join(c for c in name if c.isalnum())
        code, agents = run_across(bed, out / run, run, scale, delay_ms, loss)
    finally:
        bed.close()
    s = json.loads((out / run / "summary.json").read_text())
    # keep what the docs point at: the report, its numbers, the log, the consensus figure
    keep = {"report.md", "summary.json", "log.txt", "consensus.png"}
    for path in (out / run).iterdir():
        if path.name not in keep:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    (out / f"{run}.log").unlink(missing_ok=True)
    drop_missing_figures(out / run / "report.md")
    return {"condition": name, "exit": [code, *agents], "events": s["events_total"],
            "events_per_agent": s["events"], "reference": s["reference"]["events_total"],
            "err": s["consensus_error_final"], "err_ref": s["reference"]["consensus_error_final"],
            "late": sum(s["late_records"]), "gaps": sum(s["gaps"]), "refetched": sum(s["refetched"]),
            "unrecovered": sum(s["unrecovered"]), "overruns": sum(s["overruns"]),
            "settle": s.get("settle_time"), "settle_ref": s.get("settle_time_reference"),
            "rtt_ms": min(c["rtt"] for c in s["clocks"].values()) * 1e3, "folder": run}


def drop_missing_figures(report: Path) -> None:
    lines = report.read_text().splitlines()
    kept = [x for x in lines if not (x.startswith("![") and not (report.parent / x.split("(")[-1].rstrip(")")).exists())]
    report.write_text("\n".join(kept) + "\n")


def table(rows: list[dict]) -> str:
    head = ("| condition | events (reference) | per agent | final consensus error (reference) | late | "
            "gaps | refetched | lost for good | settles below 1e-2 at (reference) | clock RTT ms |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        settle = "never" if r["settle"] is None else f"{r['settle']:.2f} s"
        lines.append(f"| {r['condition']} | {r['events']} ({r['reference']}) | {r['events_per_agent']} | "
                     f"{r['err']:.3e} ({r['err_ref']:.3e}) | {r['late']} | {r['gaps']} | "
                     f"{r['refetched']} | {r['unrecovered']} | {settle} ({r['settle_ref']:.2f} s) | "
                     f"{r['rtt_ms']:.1f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/netem")
    p.add_argument("--scale", type=float, default=1.0)
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, delay, loss in CONDITIONS:
        rows.append(one(name, delay, loss, a.scale, out))
        print(json.dumps(rows[-1]), flush=True)
    text = table(rows)
    (out / "table.md").write_text(f"Paper's example, scale {a.scale:g}, four namespaces.\n\n" + text)
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
