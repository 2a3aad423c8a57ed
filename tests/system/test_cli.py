"""The command line as a user meets it: clear one-line errors, exit code 2, JSON output."""

import json
import re

import pytest

from tests.lib.runs import SCENARIOS, etcnet

PAPER = (SCENARIOS / "paper.toml").read_text()


def _variant(tmp_path, old: str, new: str, name="bad.toml"):
    text = PAPER
    for o, n in zip(old.split("|"), new.split("|")):
        assert o in text
        text = text.replace(o, n, 1)
    path = tmp_path / name
    path.write_text(text)
    return path


BAD = {
    "wrong shape of B": ("B = [[1.0], [1.0]]", "B = [[1.0, 0.0, 2.0]]", "system.B"),
    "ragged A": ("A = [[0.0, 1.0], [-1.0, 0.0]]", "A = [[0.0, 1.0], [-1.0]]", "system.A"),
    "x0 wrong count": ("x0 = [[0.4, 0.3], ", "x0 = [", "agents.x0"),
    "not a Laplacian": ("[-1,  1,  0,  0,  0,  0],", "[-1,  2,  0,  0,  0,  0],", "graph.laplacian"),
    # {1, 4} and {5, 6} then only hear each other
    "no spanning tree": ("[ 3,  0,  0, -1, -1, -1],|[ 0,  0,  0, -1,  1,  0],",
                         "[ 1,  0,  0, -1,  0,  0],|[ 0,  0,  0,  0,  1, -1],", "graph.spanning_tree"),
    "NaN in K": ("K = [[-2.2, -1.1]]", "K = [[nan, -1.1]]", "system.K"),
    "unknown key": ("sigma = 0.0", "sigma = 0.0\nsigmaa = 1.0", "run.sigmaa"),
    "alpha out of bound": ("alpha = 0.4", "alpha = 0.5", "trigger.alpha"),
    "unknown rule": ('rule = "predictor"', 'rule = "magic"', "trigger.rule"),
    "T not a whole number of steps": ("T = 20.0", "T = 20.005", "run.T"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_gives_one_clear_line_and_exit_2(tmp_path, case):
    old, new, field = BAD[case]
    res = etcnet("simulate", str(_variant(tmp_path, old, new)))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert field in lines[0] and lines[0].startswith("etcnet: ")


def test_wrong_shape_names_expected_and_found(tmp_path):
    res = etcnet("check", str(_variant(tmp_path, "B = [[1.0], [1.0]]", "B = [[1.0], [1.0], [2.0]]")))
    assert res.returncode == 2
    assert "expected a 2 x c matrix" in res.stderr and "shape (3, 1)" in res.stderr


def test_theorem1_violation_refused_then_diverges_with_force(tmp_path):
    path = _variant(tmp_path, "K = [[-2.2, -1.1]]", "K = [[2.2, 1.1]]")
    chk = etcnet("check", str(path))
    assert chk.returncode == 2 and "NOT Hurwitz" in chk.stdout
    refused = etcnet("simulate", str(path))
    assert refused.returncode == 2 and "theorem1" in refused.stderr
    forced = etcnet("simulate", str(path), "--force", "--json", "--rule", "zero-input")
    assert forced.returncode == 0, forced.stderr
    out = json.loads(forced.stdout)
    assert out["consensus_error_final"] > 1e3  # ||delta(0)|| is about 0.9


def test_check_prints_every_closed_loop_eigenvalue():
    res = etcnet("check", str(SCENARIOS / "paper.toml"))
    assert res.returncode == 0
    assert len(re.findall(r"lambda = .*\[ok\]", res.stdout)) == 5
    assert "result: ok" in res.stdout


def test_check_designs_gain_when_K_omitted():
    res = etcnet("check", str(SCENARIOS / "ring10.toml"))
    assert res.returncode == 0 and "designed, c =" in res.stdout


def test_simulate_json_and_csv(tmp_path):
    res = etcnet("simulate", str(SCENARIOS / "paper.toml"), "--json", "--out", str(tmp_path / "o"))
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for key in ("events", "events_total", "min_inter_event", "consensus_error_final", "messages",
                "handshake_messages"):
        assert key in out
    assert sum(out["events"]) == out["events_total"]
    events = (tmp_path / "o" / "events.csv").read_text().strip().splitlines()
    assert len(events) == 1 + out["events_total"]
    traj = (tmp_path / "o" / "trajectories.csv").read_text().splitlines()
    assert len(traj) == 1 + 2001


HEAVY = ("zenoh", "foxglove", "matplotlib")


@pytest.mark.parametrize("argv", [["--help"], ["check", str(SCENARIOS / "paper.toml")]])
def test_help_and_check_load_no_zenoh_foxglove_or_matplotlib(argv):
    # what the command line loads for the commands a user types first: the table, the maths
    import subprocess
    import sys

    from tests.lib.runs import REPO

    code = ("import sys\nfrom supervisor.cli.main import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\nprint(sorted({m.split('.')[0] for m in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code, *argv], cwd=REPO, capture_output=True,
                         text=True, timeout=60)
    loaded = eval(out.stdout.strip().splitlines()[-1])  # the list printed last
    assert "supervisor" in loaded and not [m for m in HEAVY if m in loaded], out.stderr
    if argv == ["--help"]:
        assert "numpy" not in loaded and "COMMAND" in out.stdout


def test_version_and_help_are_for_users():
    from importlib.metadata import version

    from supervisor.cli.main import COMMANDS

    res = etcnet("--version")
    assert res.returncode == 0 and res.stdout == f"etcnet {version('etcnet')}\n", res
    res = etcnet("--help")
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("usage: etcnet ") and "Liu, Sun, Dou" in res.stdout
    assert all(f"    {c.name}" in res.stdout for c in COMMANDS), res.stdout
    # no module paths, no reST of a developer's docstring
    assert "supervisor/" not in res.stdout and "``" not in res.stdout, res.stdout


def test_compare_into_a_closed_pipe_says_nothing(tmp_path):
    """`etcnet compare A B | head`: the reader gone before the first line is not an error."""
    import subprocess
    import sys

    from tests.lib.runs import REPO
    from tests.lib.synthetic import write_run

    a = write_run(tmp_path / "a", scenario=SCENARIOS / "paper.toml", rule="predictor")
    b = write_run(tmp_path / "b", scenario=SCENARIOS / "paper.toml", rule="zero-input")
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "compare", str(a), str(b),
                             "--figure", str(tmp_path / "c.png")], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # as head does once it has its lines
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == "", err


def test_sweep_help_says_the_lists_are_comma_separated():
    res = etcnet("sweep", "--help")
    flat = " ".join(res.stdout.split())
    for flag in ("--c0", "--c1", "--alpha", "--levels", "--window"):
        assert re.search(rf"{flag} \S+ [^-]*comma-separated", flat), (flag, flat)
