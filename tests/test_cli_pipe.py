"""A reader that leaves early (``squeal sweep ... | head``) ends the command quietly, without a traceback."""

from __future__ import annotations

import subprocess
import sys


def test_sweep_into_a_closed_pipe_prints_no_traceback() -> None:
    cmd = [sys.executable, "-m", "squeal_model", "sweep", "--preset", "paper"]
    cmd += ["--mu-start", "0.05", "--mu-stop", "1", "--mu-step", "0.0001"]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        first = proc.stdout.readline()  # the header; the table's ~9500 rows overfill the pipe after this
        proc.stdout.close()
        err = proc.stderr.read().decode()
        assert proc.wait() == 141
    assert b"mu" in first
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
