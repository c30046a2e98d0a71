"""Stopping on SIGTERM / Ctrl-C: the first signal asks, the job checkpoints, a second one ends."""

from __future__ import annotations

import signal
import threading

import pytest

from lidar_nav_envs.stopping import StopRequest, stop_on_signals


def test_the_first_signal_only_sets_the_request_and_the_handlers_come_back():
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as request:
        assert request.signal is None
        signal.raise_signal(signal.SIGTERM)  # without the handler this would end pytest
        assert request.signal == signal.SIGTERM and request.name == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_second_signal_stops_at_once():
    # Ctrl-C as in a foreground process (a shell starts background jobs with SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), stop_on_signals() as request:
            signal.raise_signal(signal.SIGINT)
            assert request.signal == signal.SIGINT
            signal.raise_signal(signal.SIGINT)
            pytest.fail("the second Ctrl-C did not stop the block")
    finally:
        signal.signal(signal.SIGINT, previous)


def test_an_ignored_signal_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with stop_on_signals() as request:
            signal.raise_signal(signal.SIGINT)
            assert request.signal is None
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_outside_the_main_thread_the_request_is_never_set():
    seen: list[StopRequest] = []

    def worker():
        with stop_on_signals() as request:
            seen.append(request)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen == [StopRequest()]


def test_train_vae_on_sigterm_checkpoints_and_exits_143(tmp_path):
    """The whole path as a batch scheduler meets it: ``lidar-nav train-vae`` in its own process."""
    import os
    import subprocess
    import sys
    import time

    pytest.importorskip("torch")
    from lidar_nav_envs.datasets import collect, preset

    collect(preset("simple", rooms=3, trajectories_per_room=1, max_steps=4, seed=0), tmp_path / "d")
    command = [sys.executable, "-m", "lidar_nav_envs.cli", "train-vae", "--model", "range"]
    command += [
        "--dataset",
        str(tmp_path / "d"),
        "--run-dir",
        str(tmp_path / "run"),
        "--latent-dim",
        "4",
    ]
    command += ["--epochs", "100000", "--batch-size", "4", "--threads", "1", "--no-fast-cpu"]
    log = tmp_path / "stderr.txt"
    with open(log, "w") as stderr:
        process = subprocess.Popen(command, stderr=stderr, stdout=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while "loss=" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)  # wait until batches are being trained
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=120)
    err = log.read_text()
    assert code == 128 + signal.SIGTERM, err
    assert "stopped by SIGTERM after" in err and "--resume" in err
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    assert os.path.getsize(tmp_path / "run" / "checkpoint.pt") > 0
