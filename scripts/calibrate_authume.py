"""The Authume P1 calibration by distribution, in this process or on Celery
(``simulator.authume_calibration``; docs/adr/0016; docs/adr/0009 for the epsilon one before).

The library mapping's substrate materials (``simulator.authume_calibration.CALIBRATION_RANGES``,
extendable with ``--range NAME=LOW:HIGH``) against the measured stops: the objective is the
CRPS (m) per block averaged over the blocks (``--objective crps_m``, default), or the KS
distance (``ks``), or epsilon of Eq. 4.21 on the runout curve (``epsilon``); each set scored on
``--repetitions`` events of one seed. With ``--holdout`` it calibrates on half of the blocks
(alternate by mass rank) and reports the other half against the uncalibrated targets.

Writes into ``--out``: ``calibrated_mapping.yaml`` (usable by ``site_import --materials`` and
``authume-report --calibrated``), ``calibration.json``, ``report_calibrated.*`` (all 41
blocks, the calibrated targets: an in-sample fit) and with ``--holdout`` ``report_holdout.*``
(the validation), with figures.

In this process (one core; the same as ``python -m simulator authume-report --calibrate``)::

    .venv/bin/python scripts/calibrate_authume.py --holdout [--out var/authume-report]

or through the application (one Celery task per evaluation, on ``--workers`` worker processes
started here; needs the database and broker of ``make demo``, or DATABASE_URL and
CELERY_BROKER_URL)::

    .venv/bin/python scripts/calibrate_authume.py --holdout --celery --workers 2

The data stay outside the project (``../shared/data/authume``; never committed): without them
the script says so and exits 0.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from calibration_cli import add_search_arguments, celery_calibration  # noqa: E402

from simulator import authume as A  # noqa: E402
from simulator import authume_calibration as AC  # noqa: E402


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="the Authume folder (default: simulator.authume's)")
    ap.add_argument("--out", default="var/authume-report", help="folder of the outputs")
    ap.add_argument("--mapping", help="starting mapping (default: landcover/authume.yaml)")
    ap.add_argument("--holdout", action="store_true", help="calibrate on half of the blocks")
    ap.add_argument("--cross", action="store_true",
                    help="two-fold cross-validation: calibrate on each half, judge every block "
                         "with the set calibrated on the other half")
    ap.add_argument("--split", choices=AC.SPLITS, default="mass",
                    help="with --holdout or --cross: how the halves are dealt (mass rank, or "
                         "field zone then mass rank)")
    ap.add_argument("--fold", type=int, choices=(0, 1), default=0,
                    help="with --holdout: 1 calibrates on the other half")
    ap.add_argument("--objective", choices=sorted(AC.OBJECTIVES), default="crps_m")
    ap.add_argument("--footprint", type=float, metavar="M",
                    help="the ground under a block of footprint radius M m (docs/adr/0023)")
    ap.add_argument("--footprint-refine", type=int, default=3, metavar="N")
    ap.add_argument("--range", action="append", metavar="NAME=LOW:HIGH",
                    help="add or replace a calibrated parameter; repeatable")
    ap.add_argument("--repetitions", type=int, default=60, help="events per evaluation")
    ap.add_argument("--eval-seed", type=int, default=2)
    ap.add_argument("--check-events", type=int, default=40, help="events of the reports")
    ap.add_argument("--check-seed", type=int, default=1, help="the reports' seed")
    ap.add_argument("--n-lhs", type=int, default=AC.DEFAULT_SEARCH["n_lhs"])
    ap.add_argument("--refine-batches", type=int, default=AC.DEFAULT_SEARCH["refine_batches"])
    ap.add_argument("--population", type=int, default=AC.DEFAULT_SEARCH["population"])
    add_search_arguments(ap, initial_step=0.25, min_step=0.005, sensitivity_span=0.3)
    ap.add_argument("--settings", default="rockrisk.settings.local", help="with --celery")
    return ap.parse_args(argv)


def celery_runner(workers: int, settings_module: str):
    """The runner of ``simulator.authume_calibration.calibrate_p1`` through the application:
    a CalibrationRun, one Celery task per evaluation."""
    os.environ.setdefault("DJANGO_SETTINGS_MODULE", settings_module)
    import django

    django.setup()

    def run(scene, target, ranges, settings, weights, repetitions, eval_seed):
        return celery_calibration(
            workers,
            prefix="authume",
            settings=settings,
            ranges=ranges,
            search=dict(weights=weights, combine="sum"),
            name=f"Authume P1 {time.strftime('%Y-%m-%d %H:%M')}",
            target=target.to_json(),
            scene=scene,
            repetitions=repetitions,
            simulation_seed=eval_seed,
        )

    return run


def main(argv=None) -> int:
    args = parse(argv)
    folder = Path(args.data) if args.data else A.default_data_dir()
    if not all((folder / f).exists() for f in A.DATA_FILES):
        print(f"skipped: data not found at {folder}")
        return 0
    ranges = dict(AC.CALIBRATION_RANGES)
    for text in args.range or []:
        name, rng = AC.parse_range(text)
        ranges[name] = rng
    search = dict(n_lhs=args.n_lhs, refine_batches=args.refine_batches,
                  population=args.population, initial_step=args.initial_step,
                  min_step=args.min_step, sensitivity_points=args.sensitivity_points,
                  sensitivity_span=args.sensitivity_span, seed=args.seed)
    runner = celery_runner(args.workers, args.settings) if args.celery else None
    data = A.load_authume(folder)
    if args.footprint is not None:
        data = data.with_footprint(args.footprint, args.footprint_refine)
    if args.cross:
        result = AC.run_cross_validation(
            data, folder, args.out, split=args.split,
            events=args.check_events, seed=args.check_seed, ranges=ranges, search=search,
            repetitions=args.repetitions, eval_seed=args.eval_seed, objective=args.objective,
            mapping=args.mapping, runner=runner)
        print(AC.format_cross_validation(result))
        return 0
    result = AC.run_calibration(
        data, folder, args.out, holdout=args.holdout,
        events=args.check_events, seed=args.check_seed, ranges=ranges, search=search,
        repetitions=args.repetitions, eval_seed=args.eval_seed, objective=args.objective,
        mapping=args.mapping, runner=runner, split=args.split, fold=args.fold)
    print(AC.format_calibration(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
