"""Celery worker processes for the scripts (benchmarks, calibrations): start, wait, stop.

Each worker is ``celery -A rockrisk worker --concurrency=1`` in its own session (so a sampler
can find its processes by session id), in the project folder, with this interpreter. The
caller has set up Django (the broker URL comes from its settings).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

__all__ = ["start_workers", "stop_workers"]


def start_workers(n: int, *, prefix: str = "bench", timeout_s: float = 120.0, env=None):
    """Start ``n`` one-slot workers named ``<prefix><i>@host`` and wait until all answer a ping
    (at most ``timeout_s``, s). Returns their ``Popen`` objects."""
    from rockrisk.celery import app

    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "celery", "-A", "rockrisk", "worker", "--concurrency=1",
             "-n", f"{prefix}{i}@%h", "--without-mingle", "--without-gossip", "-l", "warning"],
            cwd=ROOT,
            env=env,
            start_new_session=True,
        )
        for i in range(n)
    ]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if len(app.control.ping(timeout=1.0) or []) >= n:
            return procs
    stop_workers(procs)
    raise SystemExit(f"the {n} Celery worker(s) did not answer in {timeout_s:.0f} s")


def stop_workers(procs) -> None:
    """Warm shutdown (SIGTERM: a running task finishes), then wait for each (60 s at most)."""
    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
    for p in procs:
        p.wait(timeout=60)


def calibration_on_workers(n: int, *, prefix: str, **start):
    """A CalibrationRun started with ``start`` (``risk.calibration.services.calibration_start``
    keyword arguments), one Celery task per evaluation on ``n`` workers started here; waits
    until it ends (progress on a terminal). Returns (the run, its wall time in s); exits with
    its error if it failed."""
    from risk.calibration import services as calibration
    from risk.core.status import Status

    workers = start_workers(n, prefix=f"{prefix}{os.getpid()}-")
    try:
        t0 = time.perf_counter()
        run = calibration.calibration_start(**start)
        while True:
            run.refresh_from_db()
            if run.status in (Status.DONE, Status.FAILED):
                break
            if sys.stderr.isatty():
                done = run.evaluations.filter(status=Status.DONE).count()
                sys.stderr.write(f"\r{done} evaluations done")
            time.sleep(1.0)
        wall = time.perf_counter() - t0
    finally:
        stop_workers(workers)
    if run.status != Status.DONE:
        raise SystemExit(f"calibration run {run.pk} failed: {run.error}")
    return run, wall
