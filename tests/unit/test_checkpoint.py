"""Agent checkpoints: atomic, newest wins, checked on load."""

import pytest

from agent import checkpoint


def test_newest_checkpoint_wins_and_load_checks_agent_and_run(tmp_path):
    path = checkpoint.path_for(tmp_path, 3)
    w = checkpoint.Writer(path)
    for k in range(200):  # the thread races the direct writes: an older one must never land last
        w.submit({"agent": 3, "run": "r", "k": 2 * k}, now=False)
        w.submit({"agent": 3, "run": "r", "k": 2 * k + 1}, now=True)
    w.flush()
    assert checkpoint.load(path, 3, "r")["k"] == 399
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left
    with pytest.raises(ValueError, match="agent: expected 4, found 3"):
        checkpoint.load(path, 4, "r")
    with pytest.raises(ValueError, match="run: expected 'other'"):
        checkpoint.load(path, 3, "other")


def test_resume_only_from_a_checkpoint_of_this_run_while_it_goes(tmp_path):
    import time

    T = 20.0
    assert not checkpoint.resumable(tmp_path, 2, "r", T)  # none yet: start afresh
    w = checkpoint.Writer(checkpoint.path_for(tmp_path, 2))
    w.submit({"agent": 2, "run": "r", "t0": time.time() - 5.0, "scale": 1.0}, now=True)
    assert checkpoint.resumable(tmp_path, 2, "r", T)
    assert not checkpoint.resumable(tmp_path, 2, "other", T)  # another run's volume
    # the same run id, its horizon past at this scale: a volume kept from an earlier run
    w.submit({"agent": 2, "run": "r", "t0": time.time() - 5.0, "scale": 4.0}, now=True)
    assert not checkpoint.resumable(tmp_path, 2, "r", T)
