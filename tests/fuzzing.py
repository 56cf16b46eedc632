"""What the seeded fuzzers share: run a batch of mutants in a child, check its lines.

Each fuzzer file is also a script: ``python FILE FIRST COUNT OUT_DIR`` prints one line per
seed, ``seed … -> OUTCOME``, its head flushed before the mutant is tried (so the last line
of a child that crashes or hangs names the mutant). An outcome starting with ``OTHER`` is
what the fuzzers look for: anything but a run or an absmc error.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest


def run_batch(script: str, first: int, count: int, out_dir: Path, timeout: float, *,
              cwd: Path | None = None, preexec_fn: Callable[[], None] | None = None
              ) -> list[str]:
    """Seeds first … first + count − 1 of ``script`` in one child; its lines, checked.

    Fails the test on a hang (naming the last mutant), a child that died, an ``OTHER``
    outcome or a line missing.
    """
    cmd = [sys.executable, "-X", "faulthandler", script, str(first), str(count), str(out_dir)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd,
                              preexec_fn=preexec_fn)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        last = out.splitlines()[-1] if out else "(no output)"
        pytest.fail(f"the fuzzer hung for {timeout} s; last mutant: {last}")
    return checked_lines(done, count)


def checked_lines(done: subprocess.CompletedProcess, count: int) -> list[str]:
    """The lines of a finished fuzzer child; fails on its death, an OTHER or a missing line."""
    lines = done.stdout.splitlines()
    if done.returncode != 0:
        last = lines[-1] if lines else "(no output)"
        pytest.fail(f"the fuzzer process died (exit {done.returncode}) at: {last}\n"
                    f"{done.stderr[-3000:]}")
    other = [line for line in lines if "-> OTHER" in line]
    assert not other, "\n".join(other)
    assert len(lines) == count, done.stderr[-3000:]
    return lines
