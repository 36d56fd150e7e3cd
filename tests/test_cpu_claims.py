"""weatherfit.plumbing.cpu_claims: one CPU per process across the machine, freed when the holder dies."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from weatherfit.plumbing import cpu_claims
from weatherfit.plumbing.cpu_claims import claim_cpu

pytestmark = pytest.mark.skipif(len(cpu_claims.usable_cpus()) < 2, reason="needs two usable CPUs")


@pytest.fixture(autouse=True)
def own_claims(tmp_path, monkeypatch):
    monkeypatch.setenv(cpu_claims.CLAIMS_DIR_ENV, str(tmp_path / "claims"))


def test_each_claim_gets_another_cpu_until_none_is_left_and_a_release_frees_one():
    cpus = cpu_claims.usable_cpus()
    held = [claim_cpu() for _ in cpus]
    assert sorted(c.cpu for c in held) == cpus
    assert claim_cpu() is None
    assert claim_cpu(wait_s=0.2) is None  # waited, still nothing
    freed = held.pop(0)
    freed.release()
    freed.release()  # twice is fine
    again = claim_cpu()
    assert again is not None and again.cpu == freed.cpu
    for c in [*held, again]:
        c.release()


def test_a_claim_held_by_another_process_is_respected_and_freed_when_it_is_killed(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from weatherfit.plumbing.cpu_claims import claim_cpu; "
         "c = claim_cpu(); print(c.cpu, flush=True); time.sleep(120)"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        theirs = int(holder.stdout.readline())
        mine = [claim_cpu() for _ in cpu_claims.usable_cpus()]
        assert theirs not in {c.cpu for c in mine if c is not None}
        assert mine[-1] is None  # one CPU is theirs
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
        after = claim_cpu()
        assert after is not None and after.cpu == theirs  # the kernel dropped the dead holder's lock
        for c in [*mine, after]:
            if c is not None:
                c.release()
    finally:
        holder.kill()
        holder.wait()
