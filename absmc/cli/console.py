"""What a command prints besides its results: progress, warnings, safety lines, faults."""

from __future__ import annotations

import sys
import time

from absmc.cli.signals import _stop

#: Exit status of a command whose run (or ``--realtime`` rehearsal) stopped on a fault.
FAULT_STATUS = 3


class Progress:
    """A one-line progress bar per run, on stderr.

    On a terminal the bar is redrawn in place at each percent. Into a file or a pipe (a CI
    log) it writes a line when a run starts, one at most every ``interval_s`` seconds while
    it runs, and one when it ends.
    """

    def __init__(self, stream=sys.stderr, width: int = 30, interval_s: float = 10.0):
        self.stream = stream
        self.width = width
        self.interval_s = interval_s
        self.tty = stream.isatty()
        self._name = None
        self._start = self._last_line = 0.0
        self._shown = -1

    def __call__(self, name: str, fraction: float) -> None:
        """Report ``fraction`` done of run ``name``."""
        _stop.check()
        now = time.perf_counter()
        if name != self._name:
            self._name, self._start, self._shown = name, now, -1
        pct = int(100 * fraction)
        if pct == self._shown:
            return
        if not self.tty:
            if pct == 0:
                self.stream.write(f"  {name:<13s} running ...\n")
                self._shown, self._last_line = pct, now
                self.stream.flush()
                return
            if pct < 100 and now - self._last_line < self.interval_s:
                return
            self._last_line = now
        self._shown = pct
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        end = "\n" if pct == 100 or not self.tty else ""
        prefix = "\r" if self.tty else ""
        elapsed = now - self._start
        self.stream.write(f"{prefix}  {name:<13s} [{bar}] {pct:3d}%  {elapsed:5.1f} s{end}")
        self.stream.flush()


def _safety_lines(results) -> list[str]:
    """Print each run's safety line (stdout); return the faults, one phrase per run."""
    from absmc.track import safety_line

    faults = []
    for name, res in results.items():
        report = res.info.get("safety")
        if report is not None:
            print(safety_line(name, report))
        if "safety_fault" in res.info:
            faults.append(f"{name}: {res.info['safety_fault']}; the run ended there")
    sys.stdout.flush()
    return faults


def _end(faults: list[str]) -> int:
    """The exit status: 0, or :data:`FAULT_STATUS` after a last line naming the faults."""
    if not faults:
        return 0
    print(f"absmc: exit status {FAULT_STATUS}: {'; '.join(faults)}; outputs written",
          flush=True)
    return FAULT_STATUS


def _print_warnings(caught) -> None:
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"absmc: warning: {text}", file=sys.stderr)
