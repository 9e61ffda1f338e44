"""Command line: ``python -m simulator run scene.yaml --out DIR``, ``foj-report`` and
``authume-report`` (the field-data validation, docs/adr/0009)."""

from __future__ import annotations

import argparse
import json
import sys
import time


class Progress:
    """A dependency-free progress bar on stderr (only when it is a terminal or forced)."""

    def __init__(self, label, enabled=None):
        self.label = label
        self.t0 = time.perf_counter()
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def __call__(self, done, total):
        if not self.enabled or total <= 0:
            return
        frac = done / total
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {done}/{total} {el:5.1f}s eta {eta:5.1f}s")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _run(args) -> int:
    from simulator.io import write_outputs
    from simulator.scene import load_scene

    sc = load_scene(args.scene)
    kw = {}
    if args.releases is not None:
        kw["n_releases"] = args.releases
    if args.seed is not None:
        kw["seed"] = args.seed
    if args.no_fragmentation:
        kw["fragmentation"] = False
    t0 = time.perf_counter()
    res = sc.simulate(
        progress=Progress(f"simulating {sc.name}", True if args.progress else None), **kw
    )
    secs = time.perf_counter() - t0
    files = write_outputs(res, args.out, control_lines=sc.control_lines, fences=sc.fences)
    s = res.summary()
    print(
        f"{sc.name}: {res.n_releases} releases, {s['fragment_count']} fragments in "
        f"{secs:.2f} s -> {args.out} ({len(files)} outputs)"
    )
    if "runout_m" in s:
        print(
            f"runout p50 {s['runout_m']['p50']:.1f} m, max {s['runout_m']['max']:.1f} m; "
            f"max energy {s['max_energy_kj']:.1f} kJ; status {s['status']}"
        )
    return 0


def _foj(args) -> int:
    from simulator.foj import foj_report, format_report

    r = foj_report(
        events=args.events,
        seed=args.seed,
        break_ratio=args.threshold,
        progress=Progress("Foj", True if args.progress else None),
    )
    print(format_report(r))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(r, fh, indent=2, default=float)
    return 0


def _authume(args) -> int:
    from pathlib import Path

    from simulator.authume import DATA_FILES, authume_report, default_data_dir, format_report

    data = Path(args.data) if args.data else default_data_dir()
    if not all((data / f).exists() for f in DATA_FILES):
        print(f"skipped: data not found at {data} (expects {', '.join(DATA_FILES)}; "
              f"pass --data or set ROCKRISK_AUTHUME_DATA)")
        return 0
    if args.feasibility is not None and (args.calibrate or args.calibrated or args.holdout
                                         or args.cross):
        from simulator.errors import ParameterError

        raise ParameterError("--feasibility probes the calibration box on its own: it takes "
                             "none of --calibrate, --calibrated, --holdout, --cross")
    if args.calibrate:
        return _authume_calibrate(args, data)
    if args.feasibility is not None:
        return _authume_feasibility(args, data)
    r = authume_report(_authume_data(args, data), events=args.events, seed=args.seed,
                       mapping=args.mapping,
                       density=args.density, out=args.out, figures=not args.no_figures,
                       progress=Progress("Authume", True if args.progress else None),
                       calibrated=args.calibrated, shape=args.shape,
                       rest_stop=args.rest_stop)
    print(format_report(r))
    return 0


def _authume_data(args, data_dir):
    """The experiment read from ``data_dir``, on the ground under a block's footprint with
    ``--footprint`` (docs/adr/0023)."""
    from simulator.authume import load_authume

    data = load_authume(data_dir)
    return data if args.footprint is None else \
        data.with_footprint(args.footprint, args.footprint_refine)


def _ranges(args) -> dict:
    """The searched ranges: CALIBRATION_RANGES (through shape_ranges with --shape), then each
    --range NAME=LOW:HIGH."""
    from simulator import authume_calibration as ac

    ranges = dict(ac.CALIBRATION_RANGES)
    if args.shape:
        ranges = ac.shape_ranges(ranges)
    for text in args.range or []:
        name, rng = ac.parse_range(text)
        ranges[name] = rng
    return ranges


def _authume_feasibility(args, data_dir) -> int:
    from simulator import authume_feasibility as af

    progress = Progress("Feasibility", True if args.progress else None)
    r = af.feasibility_probe(_authume_data(args, data_dir), sets=args.feasibility,
                             events=args.events,
                             seed=args.seed, probe_seed=args.probe_seed, ranges=_ranges(args),
                             mapping=args.mapping, density=args.density, shape=args.shape,
                             rest_stop=args.rest_stop, confirm=args.confirm,
                             progress=progress)
    af.write_feasibility(r, args.out)
    print(af.format_feasibility(r))
    return 0


def _authume_calibrate(args, data_dir) -> int:
    from simulator import authume_calibration as ac

    ranges = _ranges(args)
    search = dict(n_lhs=args.n_lhs, refine_batches=args.refine_batches,
                  population=args.population, seed=args.search_seed)
    if args.cross:
        result = ac.run_cross_validation(
            _authume_data(args, data_dir), data_dir, args.out, split=args.split, events=args.events,
            seed=args.seed, ranges=ranges, search=search, repetitions=args.repetitions,
            eval_seed=args.eval_seed, objective=args.objective, mapping=args.mapping,
            density=args.density, shape=args.shape, rest_stop=args.rest_stop)
        print(ac.format_cross_validation(result))
        return 0
    result = ac.run_calibration(
        _authume_data(args, data_dir), data_dir, args.out, holdout=args.holdout, events=args.events,
        seed=args.seed, figures=not args.no_figures, ranges=ranges, search=search,
        repetitions=args.repetitions, eval_seed=args.eval_seed, objective=args.objective,
        mapping=args.mapping, density=args.density, shape=args.shape,
        rest_stop=args.rest_stop, split=args.split, fold=args.fold)
    print(ac.format_calibration(result))
    return 0


def _authume_arguments(a) -> None:
    """The calibration options of ``authume-report``."""
    from simulator.authume_calibration import DEFAULT_SEARCH, OBJECTIVES, SPLITS

    a.add_argument("--calibrate", action="store_true",
                   help="calibrate the library mapping on P1 by distribution (in this "
                        "process; on Celery: scripts/calibrate_authume.py --celery), then "
                        "report it (report_calibrated.*)")
    a.add_argument("--holdout", action="store_true",
                   help="with --calibrate: calibrate on half of the blocks (alternate by mass "
                        "rank) and judge the other half against the uncalibrated targets "
                        "(report_holdout.*)")
    a.add_argument("--cross", action="store_true",
                   help="with --calibrate: two-fold cross-validation (calibrate on each half, "
                        "judge the other half with that set; every block's CRPS and PIT out "
                        "of sample; cross_validation.json, report_cross.txt)")
    a.add_argument("--split", choices=SPLITS, default="mass",
                   help="with --holdout or --cross: deal the halves by mass rank, or by the "
                        "field zone of the stop then mass rank")
    a.add_argument("--fold", type=int, choices=(0, 1), default=0,
                   help="with --holdout: 1 calibrates on the other half")
    a.add_argument("--objective", choices=sorted(OBJECTIVES), default="crps_m")
    a.add_argument("--repetitions", type=int, default=60, help="events per evaluation")
    a.add_argument("--eval-seed", type=int, default=2, help="the evaluations' seed (the "
                   "reports use --seed)")
    a.add_argument("--range", action="append", metavar="NAME=LOW:HIGH",
                   help="add or replace a calibrated parameter (a Material field, "
                        "field@class, or a SimulationParams scalar); repeatable")
    a.add_argument("--n-lhs", type=int, default=DEFAULT_SEARCH["n_lhs"])
    a.add_argument("--refine-batches", type=int, default=DEFAULT_SEARCH["refine_batches"])
    a.add_argument("--population", type=int, default=DEFAULT_SEARCH["population"])
    a.add_argument("--search-seed", type=int, default=0)
    a.add_argument("--feasibility", type=int, metavar="SETS",
                   help="instead of a report: judge SETS Latin-hypercube sets of the "
                        "calibration ranges (and --range) on all blocks against the "
                        "calibrated targets (feasibility.json, feasibility.txt)")
    a.add_argument("--probe-seed", type=int, default=0, help="the feasibility sets' seed")
    a.add_argument("--confirm", type=int, default=5,
                   help="with --feasibility: the best sets run again on --seed + 1")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m simulator", description="RockRisk rockfall trajectory simulator"
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene file and write its outputs")
    r.add_argument("scene", help="scene YAML (or the name of a shipped scene: example, foj)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--releases", type=int, help="number of releases (overrides the scene)")
    r.add_argument("--seed", type=int, help="seed (overrides the scene)")
    r.add_argument("--no-fragmentation", action="store_true")
    r.add_argument("--progress", action="store_true", help="force the progress bar")
    r.set_defaults(func=_run)
    f = sub.add_parser("foj-report", help="the Foj quarry validation against the thesis")
    f.add_argument("--events", type=int, default=100)
    f.add_argument("--seed", type=int)
    f.add_argument("--threshold", type=float, help="breakage threshold (MinAreaRatio)")
    f.add_argument("--json", help="also write the report as JSON here")
    f.add_argument("--progress", action="store_true")
    f.set_defaults(func=_foj)
    a = sub.add_parser("authume-report",
                       help="Authume P1 field data, uncalibrated: runouts against 41 stops")
    a.add_argument("--data", help="folder of the Authume data (default: "
                                  "$ROCKRISK_AUTHUME_DATA or ../shared/data/authume)")
    a.add_argument("--out", default="var/authume-report",
                   help="folder for report.json, report.txt and the PNG figures")
    a.add_argument("--events", type=int, default=40, help="drops of the 41 blocks")
    a.add_argument("--seed", type=int, default=1)
    a.add_argument("--mapping", help="land-cover mapping file (YAML/JSON) for the library run "
                                     "(default: simulator/landcover/authume.yaml)")
    a.add_argument("--density", type=float, default=2650.0, help="kg/m3")
    a.add_argument("--calibrated", help="a calibrated mapping (scripts/calibrate_authume.py's "
                                        "calibrated_mapping.yaml): a third run, judged "
                                        "against the calibrated targets; writes "
                                        "report_calibrated.* and *_calibrated.png")
    a.add_argument("--no-figures", action="store_true")
    a.add_argument("--progress", action="store_true")
    a.add_argument("--shape", action="store_true",
                   help="each block's own lever scale (L1/2)/R for the off-centre law, "
                        "times the material's lever_share (docs/adr/0021; off by default)")
    a.add_argument("--footprint", type=float, metavar="M",
                   help="every run on the ground under a block of footprint radius M (m): "
                        "the DEM's highest point within M (docs/adr/0023; off by default; "
                        "0 with --footprint-refine N > 1: the refined grid alone)")
    a.add_argument("--footprint-refine", type=int, default=3, metavar="N",
                   help="with --footprint: the fine grid's nodes per DEM cell edge (odd "
                        "keeps the DEM's nodes)")
    a.add_argument("--rest-stop", action="store_true",
                   help="below the stop speed a block stops only where the slope is not "
                        "steeper than its rolling-resistance angle (docs/adr/0021; off)")
    _authume_arguments(a)
    a.set_defaults(func=_authume)
    args = ap.parse_args(argv)
    from simulator.errors import SimulatorError

    try:
        return args.func(args)
    except SimulatorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
