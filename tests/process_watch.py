"""Every descendant process of a pid, seen while it runs: for tests that kill a driver and
check that none of its workers (also those started late, and their children) outlive it."""
from __future__ import annotations

import threading
from pathlib import Path


def _stat(pid: int) -> list[str] | None:
    """Fields of /proc/PID/stat after the command name (state first), or None when gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None


def descendants(root: int) -> dict[int, str]:
    """pid -> start time (clock ticks since boot, tells a reused pid apart) of every living
    descendant of ``root``."""
    parent: dict[int, int] = {}
    start: dict[int, str] = {}
    for entry in Path("/proc").glob("[0-9]*"):
        fields = _stat(int(entry.name))
        if fields is not None:
            parent[int(entry.name)], start[int(entry.name)] = int(fields[1]), fields[19]
    out: dict[int, str] = {}
    frontier = [root]
    while frontier:
        p = frontier.pop()
        for child, ppid in parent.items():
            if ppid == p and child not in out:
                out[child] = start[child]
                frontier.append(child)
    return out


def alive(pid: int, started: str) -> bool:
    """True while ``pid`` is the same process (same start time) and not a zombie."""
    fields = _stat(pid)
    return fields is not None and fields[19] == started and fields[0] not in ("Z", "X")


class DescendantWatch:
    """Poll ``root``'s descendants every ``interval`` s in a thread until :meth:`stop`;
    :attr:`seen` keeps every one ever observed."""

    def __init__(self, root: int, interval: float = 0.02) -> None:
        self.root, self.interval = root, interval
        self.seen: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.seen.update(descendants(self.root))
            self._stop.wait(self.interval)

    def __enter__(self) -> DescendantWatch:
        self._thread.start()
        return self

    def stop(self) -> None:
        """Take a last look and stop polling."""
        self.seen.update(descendants(self.root))
        self._stop.set()
        self._thread.join(timeout=10)

    def __exit__(self, *exc) -> None:
        self.stop()

    def survivors(self) -> list[int]:
        """The seen processes still running."""
        return [p for p, s in self.seen.items() if alive(p, s)]
