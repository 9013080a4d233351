"""Shared by the CLI tests that kill a study mid-way: start a command, SIGKILL it once enough rows
of its results file are finished on disk (read from the SWMR partial while it writes)."""

import signal
import subprocess
import time

import h5py
import numpy as np


def kill_once_rows_are_written(command, partial, rows, cwd, timeout=60.0):
    """Runs command (a list) in cwd and kills it once `rows` rows of `partial` have their index
    written, or when it ends by itself. Returns (exit code, rows finished when it was killed)."""
    code, done, _ = signal_once_rows_are_written(command, partial, rows, cwd, signal.SIGKILL, timeout)
    return code, done


def signal_once_rows_are_written(command, partial, rows, cwd, sig, timeout=60.0):
    """As kill_once_rows_are_written, with the signal sig; returns (exit code, rows finished when
    it was signalled, its stderr as text)."""
    proc = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline, done = time.time() + timeout, 0
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
        try:
            with h5py.File(partial, "r", swmr=True) as f:
                done = int(np.sum(f["samples/index"][:] >= 0))  # -1 until the row is written
        except (OSError, KeyError):
            continue
        if done >= rows:
            break
    if proc.poll() is None:
        proc.send_signal(sig)
    _, err = proc.communicate()
    return proc.returncode, done, err.decode(errors="replace")
