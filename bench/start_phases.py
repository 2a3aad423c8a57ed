"""Where one agent's start CPU goes, phase by phase up to its 'joined' line, fresh or forked.

Usage: python bench/start_phases.py [--sizes 6,100,200] [--repeat 3]

One agent of a scenario (the paper's for 6, random digraphs otherwise) against an ``etcnet
router``, the CPU of each phase (``time.process_time``; the median of ``--repeat`` tries):

- fresh: a new interpreter, as ``--launcher subprocess`` starts it (its own start and this
  script's import count as "interpreter");
- forked: a child of a parent that imported what agent/forkserver.py imports and warmed the
  scenario and its model, as ``--launcher fork`` starts it.

The phases: the interpreter, numpy, scipy.linalg, the other agent modules, zenoh with the transport, the command
line with its scenario, the session's open, the node (model, core, declarations, token).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

PHASES = ("interpreter", "numpy", "scipy.linalg", "agent modules", "zenoh + transport", "command line",
          "session open", "node (model, core, token)")


def phases(argv: list[str], loader=None) -> dict[str, float]:
    """Start one agent up to its liveliness token; CPU seconds of each phase."""
    # a fresh process has spent this much by now (a forked one starts at zero)
    marks = {"interpreter": time.process_time()}
    last = marks["interpreter"]

    def mark(name: str) -> None:
        nonlocal last
        now = time.process_time()
        marks[name], last = now - last, now

    import numpy  # noqa: F401
    mark("numpy")
    import scipy.linalg  # noqa: F401
    mark("scipy.linalg")
    import agent.args  # noqa: F401
    import agent.node  # noqa: F401
    mark("agent modules")
    import zenoh
    import agent.__main__ as main_module
    from transport.agent_link import AgentLink
    from transport.session import open_session
    mark("zenoh + transport")
    conf, sc, opts = main_module.parse(argv, *([loader] if loader else []))
    mark("command line")
    zenoh.init_log_from_env_or("error")
    with open_session(conf, opts.connect, lambda line: None) as session:
        mark("session open")
        node = agent.node.AgentNode(sc, opts, lambda put, reply, nbrs: AgentLink(
            session, opts.run, opts.agent_id, nbrs, put, reply))
        mark("node (model, core, token)")
        node.close()
    return marks


def fresh(argv: list[str]) -> dict[str, float]:
    out = subprocess.run([sys.executable, __file__, "--child", json.dumps(argv)], capture_output=True,
                         text=True, cwd=REPO, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def forked(argv: list[str]) -> dict[str, float]:
    """A child of a parent set up as the fork server sets itself up (no Zenoh in the parent)."""
    code = ("import json, os, sys; sys.path.insert(0, sys.argv[1]);"
            "import agent.forkserver as fs, importlib, gc;"
            "[os.environ.setdefault(k, v) for k, v in fs.ONE_THREAD.items()];"
            "[importlib.import_module(m) for m in fs.PRELOAD];"
            "argv = json.loads(sys.argv[2]); cache = fs.Scenarios(); cache.warm(argv); gc.freeze();"
            "from bench.start_phases import phases;"
            "r, w = os.pipe(); pid = os.fork();"
            "pid or (os.write(w, json.dumps(phases(argv, cache.load)).encode()), os._exit(0));"
            "os.close(w); os.waitpid(pid, 0); print(os.read(r, 1 << 16).decode())")
    out = subprocess.run([sys.executable, "-c", code, str(REPO), json.dumps(argv)], capture_output=True,
                         text=True, cwd=REPO, check=True, env={**os.environ})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="6,100,200")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(phases(json.loads(a.child))))
        return
    from bench.realtime import paper, random_scenario
    from transport.config import free_port

    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l", f"tcp/127.0.0.1:{port}"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO)
    sizes = [int(n) for n in a.sizes.split(",")]
    table: dict[tuple[str, int], dict[str, float]] = {}
    try:
        assert "listening" in router.stdout.readline(), "router did not start"
        with tempfile.TemporaryDirectory() as tmp:
            for N in sizes:
                sc = Path(tmp) / f"s{N}.toml"
                sc.write_text(paper(4.0) if N == 6 else random_scenario(N, 4.0))
                argv = [str(sc), "--id", "1", "--run", "phases", "-e", f"tcp/127.0.0.1:{port}"]
                for how, start in (("fresh", fresh), ("forked", forked)):
                    tries = [start(argv) for _ in range(a.repeat)]
                    table[how, N] = {p: statistics.median(t[p] for t in tries) for p in PHASES}
    finally:
        router.terminate()
        router.wait(timeout=10)
    cols = [(how, N) for N in sizes for how in ("fresh", "forked")]
    print(f"CPU ms of one agent's start up to 'joined', median of {a.repeat}; {os.cpu_count()} cores")
    print(f"{'phase':<28}" + "".join(f"{how + ' ' + str(N):>12}" for how, N in cols))
    for p in PHASES + ("total",):
        cells = [sum(table[c].values()) if p == "total" else table[c][p] for c in cols]
        print(f"{p:<28}" + "".join(f"{1e3 * v:>12.1f}" for v in cells))


if __name__ == "__main__":
    main()
