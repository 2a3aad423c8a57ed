"""Agent checkpoints: whole or not read, newest wins, checked on load."""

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
    # its two slot files, the two of its records' notes and nothing else (no temporary file)
    files = {*checkpoint.slots(path), *checkpoint.slots(checkpoint.sent_path(path))}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in files)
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


def test_a_torn_write_leaves_the_checkpoint_before_it_and_a_restart_writes_above_it(tmp_path):
    path = checkpoint.path_for(tmp_path, 1)
    w = checkpoint.Writer(path)
    with pytest.raises(FileNotFoundError, match="no whole checkpoint"):
        checkpoint.load(path, 1, "r")  # slot files made, nothing written yet
    for k in range(3):
        w.submit({"agent": 1, "run": "r", "k": k, "pad": bytes(5000)}, now=True)
    # the writes went to slots a, b, a; the agent is killed in the middle of its next one: the
    # slot it wrote to (b, the older, k = 1) holds the new header and only part of the pickle
    torn = checkpoint.slots(path)[1]
    whole = checkpoint.HEADER.pack(checkpoint.MAGIC, 4, 6000, 0) + bytes(100)
    torn.write_bytes(whole + torn.read_bytes()[len(whole):])
    assert checkpoint.load(path, 1, "r")["k"] == 2
    # restarted: its versions go on above the folder's, so its first checkpoint is the newest
    again = checkpoint.Writer(path)
    again.submit({"agent": 1, "run": "r", "k": 10}, now=True)
    assert checkpoint.load(path, 1, "r")["k"] == 10
    again.submit({"agent": 1, "run": "r", "k": 11}, now=True)
    assert checkpoint.load(path, 1, "r")["k"] == 11


def test_the_record_noted_before_its_send_is_the_last_sent_of_this_run_only(tmp_path):
    path = checkpoint.path_for(tmp_path, 2)
    w = checkpoint.Writer(path)
    assert checkpoint.last_sent(path, "r") is None
    for seq in range(5):
        w.sending("r", seq, b"record %d" % seq)
    assert checkpoint.last_sent(path, "r") == (4, b"record 4")
    assert checkpoint.last_sent(path, "other") is None  # a volume kept from another run
    # restarted in another run with the same folder: its notes are the newest
    again = checkpoint.Writer(path)
    again.sending("s", 0, b"first")
    assert checkpoint.last_sent(path, "s") == (0, b"first")
