"""Every bad option and OS error a new user can make: one line naming it, exit 2, no traceback,
nothing left running (one case per item)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from protocol.wire import keys
from transport.config import free_port, make_config
from transport.liveliness import live_tokens
from tests.lib.runs import LIMITS, REPO, SCENARIOS, jsonl_has, wait_for

PAPER = str(SCENARIOS / "paper.toml")
LIVE_RUN = "live-run-1"
FULL_RUN = "full-run-1"


def _cases(tmp: Path, live_port: int, full_port: int = 0) -> list[tuple[str, list[str], str]]:
    """(case, argv after 'etcnet', what the line must name)."""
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
    # it waits for agents as long as the module's cases take (the default join timeout is 60 s)
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", PAPER, "--external",
                             "--run-id", LIVE_RUN, "-l", f"tcp/127.0.0.1:{port}", "--out", str(out),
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


CASE_NAMES = [c[0] for c in _cases(Path("/tmp"), 0)]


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
    assert "\n" not in err and "Traceback" not in err, err
    assert named in err, err
    assert _ours() - before - {live_pid} == set(), "processes left running"
    print(f"\n{case}: {err}")
