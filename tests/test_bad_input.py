"""Every bad option and OS error a new user can make: one line naming it, exit 2, no traceback,
nothing left running (one case per item of issue 9's list)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from protocol import keys
from supervisor.session import free_port, make_config
from transport.liveliness import live_tokens
from tests.conftest import LIMITS, REPO, SCENARIOS, odd_agent_out, wait_for

PAPER = str(SCENARIOS / "paper.toml")
LIVE_RUN = "live-run-1"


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


def _cases(tmp: Path, live_port: int) -> list[tuple[str, list[str], str]]:
    """(case, argv after 'etcnet', what the line must name)."""
    user = tmp / "user"
    a_file = tmp / "a-file"
    a_file.write_text("x")
    binary = tmp / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    run = ["run", PAPER, "--out", str(tmp / "out")]
    return [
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
        ("run id with wildcards", [*run, "--run-id", "a/b*"], "--run-id"),
        ("second supervisor on a live run", ["run", PAPER, "--external", "--run-id", LIVE_RUN,
                                             "-e", f"tcp/127.0.0.1:{live_port}",
                                             "--out", str(tmp / "o5")], "--run-id"),
        ("router unreachable", [*run, "-e", "tcp/127.0.0.1:1", "--router-timeout", "1"], "-e"),
        ("cfg without colon", [*run, "--cfg", "nonsense"], "--cfg"),
        # a rule of one's own (docs/rules.md): found, its parameters and its contract checked
        ("rule not importable", [*run, "--rule", "nosuch.module:Rule"], "nosuch.module"),
        ("rule module raises", ["run", str(user_scenario(user, "broken:Rule")), "--out",
                                str(tmp / "o6")], "RuntimeError: this module does not import"),
        ("rule class missing", [*run, "--rule", "examples.rules.dynamic:Nope"], "'Nope'"),
        ("rule name unknown", [*run, "--rule", "no-such-rule"], "etcnet.rules"),
        ("rule spec garbled", [*run, "--rule", "periodic(period=2"], "--rule"),
        ("rule parameter missing", ["run", str(user_scenario(user, "needs:Gain")), "--out",
                                    str(tmp / "o7")], "trigger.params.gain"),
        ("rule parameter ill-typed", ["run", str(user_scenario(user, "periodic", 'period = "12"')),
                                      "--out", str(tmp / "o8")], "trigger.params.period"),
        ("rule parameter ill-typed on the command line", [*run, "--rule", "periodic(period=1.5)"],
         "trigger.params.period"),
        ("rule parameter unknown", [*run, "--rule", "periodic(speed=2)"], "trigger.params.speed"),
        ("rule prediction unknown", ["run", str(user_scenario(user, "magic:Magic")), "--out",
                                     str(tmp / "o9")], "prediction"),
        ("rule fires out of shape", ["run", str(user_scenario(user, "floaty:Floaty")), "--out",
                                     str(tmp / "o10")], "fires()"),
        ("sweep rule ill-typed", ["sweep", PAPER, "--rules", "zero-input,periodic(period=0)",
                                  "--out", str(tmp / "o11")], "--rules"),
        ("sweep periods zero", ["sweep", PAPER, "--periods", "0,4", "--out", str(tmp / "o12")],
         "--periods"),
        ("simulate rule not importable", ["simulate", PAPER, "--rule", "nosuch:Rule"], "nosuch"),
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
        if cwd == str(REPO) and (b"-m agent" in cmd or b"-m supervisor" in cmd):
            found.add(int(proc.name))
    return found


@pytest.fixture(scope="module")
def live_supervisor(tmp_path_factory):
    """An external supervisor waiting for agents of LIVE_RUN, with its embedded router."""
    port = free_port()
    out = tmp_path_factory.mktemp("live") / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", PAPER, "--external",
                             "--run-id", LIVE_RUN, "-l", f"tcp/127.0.0.1:{port}", "--out", str(out)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])) as s:
            wait_for(lambda: live_tokens(s, keys.supervisor_alive(LIVE_RUN)), LIMITS.event,
                     "the first supervisor's token")
        yield port, proc.pid
    finally:
        proc.terminate()
        proc.wait(timeout=LIMITS.event)


CASE_NAMES = [c[0] for c in _cases(Path("/tmp"), 0)]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_is_one_line_naming_it_exit_2(case, tmp_path, live_supervisor):
    port, live_pid = live_supervisor
    _, argv, named = next(c for c in _cases(tmp_path, port) if c[0] == case)
    before = _ours()
    res = subprocess.run([sys.executable, "-m", "supervisor", *argv], cwd=REPO, capture_output=True,
                         text=True, timeout=LIMITS.command)
    err = res.stderr.strip()
    assert res.returncode == 2, (res.returncode, err, res.stdout[-500:])
    assert "\n" not in err and "Traceback" not in err, err
    assert named in err, err
    assert _ours() - before - {live_pid} == set(), "processes left running"
    print(f"\n{case}: {err}")


def test_agents_whose_rule_source_differs_are_refused_at_the_handshake(tmp_path):
    """Same scenario, same rule name and parameters; agent 3's rule file differs by a comment.
    The supervisor refuses the start in one line naming the rule (exit 3), every agent stops."""
    from protocol.fingerprint import halves

    ours = user_scenario(tmp_path / "a", "needs:Gain", "gain = 2.0")
    theirs = user_scenario(tmp_path / "b", "needs:Gain", "gain = 2.0")
    (tmp_path / "b" / "needs.py").write_text(RULES_OF_A_USER["needs.py"] + "# edited\n")
    check = [sys.executable, "-c", "import sys; from protocol.fingerprint import fingerprint; "
             "from protocol.scenario import load; print(fingerprint(load(sys.argv[1])))"]
    hashes = [subprocess.run([*check, str(p)], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.strip() for p in (ours, theirs)]
    assert halves(hashes[0])[0] == halves(hashes[1])[0] and hashes[0] != hashes[1]
    before = _ours()
    code, err, codes = odd_agent_out(ours, theirs, "rulesrc1", tmp_path / "run")
    err = err.strip()
    assert code == 3, err
    assert "\n" not in err and "Traceback" not in err, err
    assert "agent 3 runs another rule" in err and "needs:Gain" in err and hashes[1] in err, err
    assert codes == [0] * 6  # every agent stopped by the supervisor, none left waiting
    assert _ours() - before == set(), "processes left running"
    print(f"\n{err}")
