"""What the two calibration scripts (``calibrate_foj.py``, ``calibrate_authume.py``) share: the
search's command-line options and the run through the application (one Celery task per
evaluation on worker processes started here, ``celery_workers.calibration_on_workers``)."""

from __future__ import annotations

import argparse
import dataclasses


def add_search_arguments(
    ap: argparse.ArgumentParser, *, initial_step: float, min_step: float, sensitivity_span: float
) -> None:
    """The search's step sizes, its sensitivity, its seed, and the Celery switch."""
    ap.add_argument("--initial-step", type=float, default=initial_step)
    ap.add_argument("--min-step", type=float, default=min_step)
    ap.add_argument("--sensitivity-points", type=int, default=5)
    ap.add_argument("--sensitivity-span", type=float, default=sensitivity_span)
    ap.add_argument("--seed", type=int, default=0, help="the search's seed")
    ap.add_argument(
        "--celery",
        action="store_true",
        help="run through risk.calibration.services: one Celery task per evaluation",
    )
    ap.add_argument("--workers", type=int, default=2, help="with --celery: worker processes")


def celery_calibration(workers: int, *, prefix: str, settings, ranges: dict, search: dict, **start):
    """A CalibrationRun of ``ranges`` searched with ``settings`` (``SearchSettings``) plus the
    ``search`` entries (weights, combine, references), ``start`` the rest of
    ``calibration_start``'s arguments; Django must be set up. Returns (the outcome in the
    shape of ``simulator.calibration.calibrate``'s, how it ran)."""
    from celery_workers import calibration_on_workers

    from risk.calibration import services as calibration
    from simulator import calibration as cal

    plan = {k: v for k, v in dataclasses.asdict(settings).items() if k != "seed"}
    plan.update(search)
    run, wall = calibration_on_workers(
        workers,
        prefix=prefix,
        parameter_ranges=ranges,
        search=plan,
        seed=settings.seed,
        **start,
    )
    history = calibration.run_history(run)
    elapsed = [e for e in run.evaluations.values_list("elapsed_s", flat=True) if e is not None]
    out = dict(
        best_parameters=run.best_parameters,
        best_epsilons=run.best_epsilons,
        best_index=cal.SearchPlan(len(ranges), settings).best(history)["index"],
        n_evaluations=run.n_evaluations,
        wall_time_s=wall,
        task_seconds=sum(elapsed),
        history=history,
        sensitivity=run.sensitivity,
        ranges=ranges,
        run_id=run.pk,
    )
    return out, f"{workers} Celery workers, run {run.pk}"
