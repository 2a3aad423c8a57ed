"""Where a user stops or is refused before a run: Ctrl-C on an agent waiting for its router or
supervisor (one line, exit 130, no traceback, nothing left running); a refused run (exit 2) leaves
no run folder."""

import signal
import subprocess
import sys

import pytest
import zenoh

from tests.lib.runs import LIMITS, REPO, SCENARIOS, assert_gone
from transport.config import free_port, make_config


def _interrupt_when(argv: list[str], waiting: str) -> tuple[int, str]:
    """Start ``etcnet agent`` with ``argv``, SIGINT it once its output says ``waiting``.

    A suite started in the background (``nohup ... &``) has SIGINT ignored, and an ignored signal
    stays ignored across exec: the agent would rightly not hear Ctrl-C. Here it is started as from
    a terminal, with SIGINT at its default.
    """
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a handler is reset at exec
    try:
        proc = subprocess.Popen([sys.executable, "-m", "agent", str(SCENARIOS / "paper.toml"),
                                 *argv], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        for line in proc.stdout:  # its own lines say what it waits for
            if waiting in line:
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=LIMITS.event)
    finally:
        proc.kill()
        proc.wait()
    assert_gone([proc.pid])
    return proc.returncode, err


def test_ctrl_c_while_waiting_for_the_router():
    code, err = _interrupt_when(["--id", "auto", "--run", "lonely", "-e",
                                 f"tcp/127.0.0.1:{free_port()}"], "waiting for the router")
    assert code == 130 and "Traceback" not in err, err
    assert err.strip() == "etcnet agent: interrupted before its run started", err


@pytest.fixture
def router_port():
    port = free_port()
    with zenoh.open(make_config("router", [], [f"tcp/127.0.0.1:{port}"], None, [])):
        yield port


def test_ctrl_c_while_waiting_for_the_supervisor(router_port):
    code, err = _interrupt_when(["--id", "auto", "--run", "lonely", "-e",
                                 f"tcp/127.0.0.1:{router_port}"], "session open")
    assert code == 130 and "Traceback" not in err, err
    assert err.strip() == "etcnet agent: interrupted before its run started", err


@pytest.mark.parametrize("flags", [["-e", "garbage"], ["--cfg", "nonsense"],
                                   ["-l", "tcp/10.99.99.99:7447"]])
def test_a_refused_run_leaves_no_run_folder(tmp_path, flags):
    """Exit 2 is 'no run folder is made' (README): not an empty one, not one with a log."""
    from tests.lib.runs import etcnet

    new, empty = tmp_path / "new", tmp_path / "empty"
    empty.mkdir()
    for out in (new, empty):
        res = etcnet("run", str(SCENARIOS / "paper.toml"), "--out", str(out), *flags,
                     timeout=LIMITS.command)
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert not new.exists() and list(empty.iterdir()) == []
