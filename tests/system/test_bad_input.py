"""Every bad option and OS error a new user can make: one line naming it, exit 2, no traceback,
nothing left running (one case per item)."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import zenoh

from protocol.wire import keys
from transport.config import free_port, make_config
from transport.liveliness import live_tokens
from tests.lib.runs import LIMITS, REPO, SCENARIOS, jsonl_has, odd_agent_out, wait_for

PAPER = str(SCENARIOS / "paper.toml")
LIVE_RUN = "live-run-1"
FULL_RUN = "full-run-1"
# two agents hearing only each other and a third alone: no directed spanning tree
ISLANDS = "laplacian = [[1, -1, 0], [-1, 1, 0], [0, 0, 0]]"


def _variant(tmp: Path, name: str, *changes: tuple[str, str]) -> str:
    """paper.toml with each (old, new) replaced once; ``laplacian`` means its whole matrix
    and the 6 initial states become 3 (a graph of 3 agents)."""
    text = Path(PAPER).read_text()
    for old, new in changes:
        if old == "laplacian":
            start = text.index("laplacian = [")
            text = text[:start] + new + text[text.index("]\n\n", start) + 1:]
            text = text.replace("[0.7, 0.0], [0.8, -0.1], [0.4, -0.2]]", "]").replace("], ]", "]]")
            continue
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return str(path)


def _scenario_cases(tmp: Path) -> list[tuple[str, list[str], str | tuple[str, ...]]]:
    """Scenario mistakes the maths cannot take, refused where the value enters."""
    no_k = ("K = [[-2.2, -1.1]]\n", "")
    return [
        ("no spanning tree, K designed", ["check", _variant(tmp, "islands", no_k, ("laplacian", ISLANDS))],
         "graph.spanning_tree"),
        ("adjacency all zeros", ["simulate", _variant(tmp, "zeros", no_k, (
            "laplacian", "adjacency = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]"))], "graph.spanning_tree"),
        ("gain design without a finite solution", ["run", _variant(
            tmp, "care", no_k, ("B = [[1.0], [1.0]]", "B = [[1e140], [1e140]]")),
            "--out", str(tmp / "o6")], "system.A, system.B"),
        ("entry beyond the magnitude the norms take", ["simulate", _variant(
            tmp, "huge", ("[0.4, 0.3]", "[1e300, 0.3]"))], "agents.x0"),
        ("one-step map overflows", ["simulate", _variant(
            tmp, "overflow", ("A = [[0.0, 1.0], [-1.0, 0.0]]", "A = [[1e5, 1.0], [-1.0, 0.0]]"))],
         "run.h"),
        ("step too small", ["simulate", _variant(tmp, "tiny", ("h = 0.01", "h = 1e-7"))],
         ("run.h", "1e+08 agent-steps")),
        ("TOML syntax error", ["check", _variant(tmp, "syntax", ("h = 0.01", "h = 0.01 0.02"))],
         (str(tmp / "syntax.toml"), "line 33")),
    ]


RULES_OF_A_USER = {
    "needs.py": "from protocol.rules import Param, Rule\n\n\nclass Gain(Rule):\n"
                "    params = {'gain': Param(float, above=0.0)}\n",
    "broken.py": "raise RuntimeError('this module does not import')\n",
    "magic.py": "from protocol.rules import Rule\n\n\nclass Magic(Rule):\n    prediction = 'magic'\n",
    "floaty.py": "from protocol.rules import Rule\n\n\nclass Floaty(Rule):\n"
                 "    def fires(self, b, memory):\n        return b.error - b.threshold\n",
}


def user_scenario(folder: Path, rule: str, params: str = "") -> Path:
    """The paper's example under ``rule``, with the rule modules above beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    for file, text in RULES_OF_A_USER.items():
        (folder / file).write_text(text)
    text = Path(PAPER).read_text().replace('rule = "predictor"', f'rule = "{rule}"')
    path = folder / f"{rule.partition(':')[0]}.toml"
    path.write_text(text.replace("[predictor]", f"[trigger.params]\n{params}\n\n[predictor]"))
    return path


def _rule_cases(tmp: Path, run: list[str]) -> list[tuple[str, list[str], str]]:
    """A rule of one's own (docs/rules.md): found, its parameters and its contract checked."""
    user = tmp / "user"

    def own(rule: str, params: str = "") -> list[str]:
        return ["run", str(user_scenario(user, rule, params)), "--out", str(tmp / "o-rule")]
    return [
        ("rule not importable", [*run, "--rule", "nosuch.module:Rule"], "nosuch.module"),
        ("rule module raises", own("broken:Rule"), "RuntimeError: this module does not import"),
        ("rule class missing", [*run, "--rule", "examples.rules.dynamic:Nope"], "'Nope'"),
        ("rule name unknown", [*run, "--rule", "no-such-rule"], "etcnet.rules"),
        ("rule spec garbled", [*run, "--rule", "periodic(period=2"], "--rule"),
        ("rule parameter missing", own("needs:Gain"), "trigger.params.gain"),
        ("rule parameter ill-typed", own("periodic", 'period = "12"'), "trigger.params.period"),
        ("rule parameter ill-typed on the command line", [*run, "--rule", "periodic(period=1.5)"],
         "trigger.params.period"),
        ("rule parameter unknown", [*run, "--rule", "periodic(speed=2)"], "trigger.params.speed"),
        ("rule prediction unknown", own("magic:Magic"), "prediction"),
        ("rule fires out of shape", own("floaty:Floaty"), "fires()"),
        ("sweep rule ill-typed", ["sweep", PAPER, "--rules", "zero-input,periodic(period=0)",
                                  "--out", str(tmp / "o-sweep")], "--rules"),
        ("sweep periods zero", ["sweep", PAPER, "--periods", "0,4", "--out", str(tmp / "o-sweep")],
         "--periods"),
        ("simulate rule not importable", ["simulate", PAPER, "--rule", "nosuch:Rule"], "nosuch"),
    ]


def _trial_cases(tmp: Path, run: list[str], a_file: Path
                 ) -> list[tuple[str, list[str], str | tuple[str, ...]]]:
    """What a new user's trial ran into: ports out of range, URLs, files named by options."""
    proxy = ["delay-proxy", "--to", "127.0.0.1:1", "--delay-ms", "1", "--listen"]
    return [
        ("foxglove port too large", [*run, "--foxglove", "99999"], ("--foxglove", "0..65535")),
        ("foxglove port negative", [*run, "--foxglove", "-5"], "--foxglove"),
        ("replay foxglove port too large", ["replay", str(tmp / "a-run"), "--foxglove", "70000"],
         "--foxglove"),
        ("foxglove-probe URL not ws", ["foxglove-probe", "garbage"], ("url", "ws://HOST:PORT")),
        ("foxglove-probe URL without port", ["foxglove-probe", "ws://127.0.0.1"], "url"),
        ("delay-proxy port too large", [*proxy, "127.0.0.1:99999"], ("--listen", "99999")),
        ("delay-proxy listen not of this host", [*proxy, "10.255.255.1:1234"],
         "--listen 10.255.255.1:1234"),
        ("tls CA missing", [*run, "--tls-ca", str(tmp / "no-ca.pem")], ("--tls-ca", "no-ca.pem")),
        ("tls cert missing", [*run, "--tls-cert", str(tmp / "no.pem"), "--tls-key", str(a_file)],
         "--tls-cert"),
        ("tls key a folder", [*run, "--tls-cert", str(a_file), "--tls-key", str(tmp)], "--tls-key"),
        ("watch credentials missing", ["watch", "r", "-e", "tcp/127.0.0.1:1", "--credentials",
                                       str(tmp / "no.cred"), "--for", "2"], "--credentials"),
        ("cfg value not JSON5", [*run, "--cfg", "transport/link/tx/lease:abc"],
         ("--cfg transport/link/tx/lease", "expected")),
        ("router agents without secure", ["router", "--agents", "3", "-l", "tcp/127.0.0.1:0"],
         "--agents: only with --secure"),
        ("k8s namespace not a label", ["deploy", "k8s", PAPER, "--namespace", "Bad_NS"],
         ("--namespace", "RFC 1123")),
        ("ragged rows, lengths in row order", ["check", _variant(tmp, "ragged", (
            "A = [[0.0, 1.0], [-1.0, 0.0]]", "A = [[0.0, 1.0], [-1.0]]"))], ("system.A", "[2, 1]")),
    ]


def _cases(tmp: Path, live_port: int, full_port: int = 0
           ) -> list[tuple[str, list[str], str | tuple[str, ...]]]:
    """(case, argv after 'etcnet', what the line must name: a string or all of a tuple)."""
    a_file = tmp / "a-file"
    a_file.write_text("x")
    binary = tmp / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    run = ["run", PAPER, "--out", str(tmp / "out")]
    held = tmp / "held"  # an earlier simulate's folder, as simulate --out leaves it
    held.mkdir(exist_ok=True)
    for name in ("trajectories.csv", "errors.csv", "events.csv", "summary.json"):
        (held / name).write_text("x")
    return [*_scenario_cases(tmp), *_rule_cases(tmp, run), *_trial_cases(tmp, run, a_file),
        ("simulate --out a folder that holds files", ["simulate", PAPER, "--out", str(held)],
         ("--out", "--overwrite")),
        ("compare a simulate --out folder", ["compare", str(held), str(held)],
         ("etcnet simulate --out", "not a run folder")),
        ("scale zero", [*run, "--scale", "0"], "--scale"),
        ("scale negative", [*run, "--scale", "-1"], "--scale"),
        ("scale nan", [*run, "--scale", "nan"], "--scale"),
        ("scale tiny", [*run, "--scale", "1e-9"], "--scale"),
        ("telemetry every zero", [*run, "--telemetry-every", "0"], "--telemetry-every"),
        ("supervisor grace negative", [*run, "--supervisor-grace", "-1"], "--supervisor-grace"),
        ("clock tolerance negative", [*run, "--clock-tolerance", "-1"], "--clock-tolerance"),
        ("scenario is a directory", ["run", str(SCENARIOS), "--out", str(tmp / "o1")], str(SCENARIOS)),
        ("scenario unreadable", ["run", "/proc/self/mem", "--out", str(tmp / "o2")], "/proc/self/mem"),
        ("scenario not text", ["run", str(binary), "--out", str(tmp / "o3")], str(binary)),
        ("scenario missing", ["run", str(tmp / "nope.toml"), "--out", str(tmp / "o4")], "nope.toml"),
        ("out is a file", ["run", PAPER, "--out", str(a_file)], "--out"),
        ("out unwritable", ["run", PAPER, "--out", str(a_file / "sub")], "--out"),
        ("endpoint garbage", [*run, "-e", "garbage"], "-e"),
        ("router listen not of this host", ["router", "-l", "tcp/10.255.255.1:7447"], "-l"),
        ("agent without endpoint", ["agent", PAPER, "--id", "1", "--run", "r"], "-e"),
        ("agent id out of range", ["agent", PAPER, "--id", "7", "--run", "r", "-e", "tcp/127.0.0.1:1"],
         "--id"),
        ("agent id neither a number nor auto", ["agent", PAPER, "--id", "any", "--run", "r", "-e",
                                                "tcp/127.0.0.1:1"], "--id"),
        ("agent auto into a full run", ["agent", PAPER, "--id", "auto", "--run", FULL_RUN,
                                        "-e", f"tcp/127.0.0.1:{full_port}"], "every id 1..6"),
        ("agent id a live agent holds", ["agent", PAPER, "--id", "2", "--run", FULL_RUN,
                                         "-e", f"tcp/127.0.0.1:{full_port}"], "--id 2"),
        ("agent of a scenario with another N", ["agent", str(SCENARIOS / "ring10.toml"), "--id", "auto",
                                                "--run", LIVE_RUN, "-e", f"tcp/127.0.0.1:{live_port}"],
         "runs 6"),
        ("run id with wildcards", [*run, "--run-id", "a/b*"], "--run-id"),
        ("second supervisor on a live run", ["run", PAPER, "--external", "--run-id", LIVE_RUN,
                                             "-e", f"tcp/127.0.0.1:{live_port}",
                                             "--out", str(tmp / "o5")], "--run-id"),
        ("router unreachable", [*run, "-e", "tcp/127.0.0.1:1", "--router-timeout", "1"], "-e"),
        ("cfg without colon", [*run, "--cfg", "nonsense"], "--cfg"),
        ("watch with another scenario than the run's", [
            "watch", LIVE_RUN, "-e", f"tcp/127.0.0.1:{live_port}", "--scenario",
            str(SCENARIOS / "ring10.toml"), "--for", "20"], ("--scenario", "[graph]")),
        ("watch with another rule than the run's", [
            "watch", LIVE_RUN, "-e", f"tcp/127.0.0.1:{live_port}", "--rule", "zero-input",
            "--for", "20"], ("--rule", "rule predictor (not zero-input)")),
        ("watch a run nobody runs", ["watch", "nobody", "-e", f"tcp/127.0.0.1:{live_port}",
                                     "--router-timeout", "2"], "RUN_ID nobody"),
        ("watch where no router answers, for 2 s", ["watch", "r", "-e", "tcp/127.0.0.1:1",
                                                     "--for", "2"], "-e"),
    ]


def _ours() -> set[int]:
    """Processes of this worktree that an etcnet command may have left (agents, supervisors)."""
    found = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
            cwd = os.readlink(proc / "cwd")
        except OSError:
            continue
        # a title (transport/title.py) from the moment it is set, the command line before
        if cwd == str(REPO) and (cmd.startswith(b"etcnet ") or b"-m agent" in cmd
                                 or b"-m supervisor" in cmd):
            found.add(int(proc.name))
    return found


@pytest.fixture(scope="module")
def live_supervisor(tmp_path_factory):
    """An external supervisor waiting for agents of LIVE_RUN, with its embedded router."""
    port = free_port()
    out = tmp_path_factory.mktemp("live") / "run"
    # it waits for agents as long as the module's cases take (the default join timeout is 60 s)
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", PAPER, "--external",
                             "--run-id", LIVE_RUN, "-l", f"tcp/127.0.0.1:{port}", "--out", str(out),
                             # live for every case of the module (it waits for agents that never come)
                             "--join-timeout", "3600"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])) as s:
            wait_for(lambda: live_tokens(s, keys.supervisor_alive(LIVE_RUN)), LIMITS.event,
                     "the first supervisor's token")
        yield port, proc.pid
    finally:
        proc.terminate()
        proc.wait(timeout=LIMITS.event)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """A run whose six agents all hold their ids: its supervisor launched them, and one step
    lasts 10 s of wall time (scale 0.001), so it stays full while the cases run."""
    port = free_port()
    out = tmp_path_factory.mktemp("full") / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", PAPER, "--scale", "0.001",
                             "--run-id", FULL_RUN, "-l", f"tcp/127.0.0.1:{port}", "--out", str(out)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for agent in range(1, 7):
            wait_for(jsonl_has(out / "lifecycle.jsonl", agent=agent, to="joined"), LIMITS.start,
                     f"agent {agent} joined")
        yield port
    finally:
        proc.terminate()
        proc.wait(timeout=LIMITS.run)  # it stops its agents and writes its report first


def _names() -> list[str]:
    # the cases write their files: into a folder of their own, gone once named
    with tempfile.TemporaryDirectory() as tmp:
        return [c[0] for c in _cases(Path(tmp), 0)]


CASE_NAMES = _names()


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_is_one_line_naming_it_exit_2(case, tmp_path, live_supervisor, request):
    port, live_pid = live_supervisor
    # only the cases that claim from it start the full run
    full = request.getfixturevalue("full_run") if FULL_RUN in " ".join(
        next(c for c in _cases(tmp_path, 0) if c[0] == case)[1]) else 0
    _, argv, named = next(c for c in _cases(tmp_path, port, full) if c[0] == case)
    before = _ours()
    res = subprocess.run([sys.executable, "-m", "supervisor", *argv], cwd=REPO, capture_output=True,
                         text=True, timeout=LIMITS.command)
    err = res.stderr.strip()
    assert res.returncode == 2, (res.returncode, err, res.stdout[-500:])
    # Zenoh's escaped newlines too ("\\n" printed as two characters)
    assert "\n" not in err and "\\n" not in err and "Traceback" not in err, err
    assert all(n in err for n in ((named,) if isinstance(named, str) else named)), err
    assert _ours() - before - {live_pid} == set(), "processes left running"
    print(f"\n{case}: {err}")


def test_agents_whose_rule_source_differs_are_refused_at_the_handshake(tmp_path):
    """Same scenario, same rule name and parameters; agent 3's rule file differs by a comment.
    The supervisor refuses the start in one line naming the rule and its source (exit 3),
    every agent stops."""
    ours = user_scenario(tmp_path / "a", "needs:Gain", "gain = 2.0")
    theirs = user_scenario(tmp_path / "b", "needs:Gain", "gain = 2.0")
    (tmp_path / "b" / "needs.py").write_text(RULES_OF_A_USER["needs.py"] + "# edited\n")
    # one process each: a module is imported once per process, under its name
    check = [sys.executable, "-c", "import sys, json; from protocol.fingerprint import "
             "fingerprint_parts; from protocol.scenario import load; "
             "print(json.dumps(fingerprint_parts(load(sys.argv[1]))))"]
    (h_ours, p_ours), (h_theirs, p_theirs) = [json.loads(subprocess.run(
        [*check, str(p)], cwd=REPO, capture_output=True, text=True, check=True).stdout)
        for p in (ours, theirs)]
    assert h_ours != h_theirs and {k for k in p_ours if p_ours[k] != p_theirs[k]} == {"rule_source"}
    src_ours, src_theirs = p_ours["rule_source"], p_theirs["rule_source"]
    before = _ours()
    code, err, codes = odd_agent_out(ours, [str(theirs)], "rulesrc1", tmp_path / "run")
    err = err.strip()
    assert code == 3, err
    assert "\n" not in err and "Traceback" not in err, err
    assert f"its rule source {src_theirs} (not {src_ours}) of needs:Gain" in err, err
    assert h_theirs in err and h_ours in err, err
    assert codes == [0] * 6  # every agent stopped by the supervisor, none left waiting
    assert _ours() - before == set(), "processes left running"
    print(f"\n{err}")
