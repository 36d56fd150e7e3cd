"""The watch the kill tests rely on sees a worker started late, after the driver forgot it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from process_watch import DescendantWatch


def test_a_late_orphaned_worker_is_a_survivor(tmp_path):
    # A driver that starts a worker only after a while, in its own session (so it is not in the
    # driver's process group), then waits: killing the driver orphans it.
    script = textwrap.dedent("""
        import subprocess, sys, time
        time.sleep(0.5)
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], start_new_session=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    with DescendantWatch(proc.pid) as watch:
        deadline = time.monotonic() + 30
        while not watch.seen and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    try:
        (worker,) = watch.seen
        assert watch.survivors() == [worker]  # a snapshot at the start would have missed it
    finally:
        for pid in watch.survivors():
            os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while watch.survivors() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert watch.survivors() == []
