"""The Foj quarry calibration validation (issue 6; thesis 4.3, Matas et al. 2020 section 5).

1. A synthetic target: the Foj scene (``simulator/scenes/foj.yaml``) simulated with the
   article's calibrated parameters (and the scene's breakage threshold) over ``--target-events``
   events of the target seed: the mean RBSD, runout and cumulative-volume distributions, the
   centre of gravity and the fragment count.
2. The calibration, from ranges of +-``--spread`` around the article's values, scoring every
   parameter set on ``--repetitions`` events of *another* seed (the same events for every set):
   a Latin hypercube, compass-search refinement, a one-at-a-time sensitivity.
3. The article's set scored on the same evaluation events: the recovered set must be no worse.

Run in-process (the Celery path, ``risk.calibration``, runs the same plan one task per
evaluation)::

    .venv/bin/python scripts/calibrate_foj.py [--json out.json] [--svg sensitivity.svg]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from simulator import calibration as cal  # noqa: E402
from simulator.scene import load_scene  # noqa: E402

#: Matas et al. (2020), section 5 (the article's na1, na2 are the simulator's a1, a2).
ARTICLE = dict(a1=0.0031, a2=0.7562, b1=-1.6125, b2=2.4875, q1=-0.5125, q2=1.0, kna=19.54,
               knb=-1.03, et05=22.6, cone_deg=83.0)


def ranges_around(values: dict, spread: float) -> dict:
    return {k: sorted([v * (1 - spread), v * (1 + spread)]) for k, v in values.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target-events", type=int, default=100)
    ap.add_argument("--target-seed", type=int, default=1)
    ap.add_argument("--repetitions", type=int, default=20, help="events per evaluation")
    ap.add_argument("--eval-seed", type=int, default=2)
    ap.add_argument("--spread", type=float, default=0.25, help="+- fraction of each value")
    ap.add_argument("--n-lhs", type=int, default=40)
    ap.add_argument("--refine", default="cmaes", choices=["cmaes", "compass"])
    ap.add_argument("--refine-batches", type=int, default=45)
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--polish-batches", type=int, default=5)
    ap.add_argument("--combine", default="sum", choices=["sum", "product", "log"])
    ap.add_argument("--weight-fragments", type=float, default=1.0,
                    help="weight of the fragment-count error in the objective (thesis "
                    "criterion 7); the three epsilons weigh 1")
    ap.add_argument("--weight-cog", type=float, default=0.1,
                    help="weight of the centre-of-gravity error (m) in the objective")
    ap.add_argument("--initial-step", type=float, default=0.2)
    ap.add_argument("--min-step", type=float, default=0.002)
    ap.add_argument("--sensitivity-points", type=int, default=5)
    ap.add_argument("--sensitivity-span", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0, help="the search's seed")
    ap.add_argument("--json", help="write the full report (with every evaluation) here")
    ap.add_argument("--svg", help="write the sensitivity plot here")
    args = ap.parse_args(argv)

    scene = load_scene("foj")
    t0 = time.perf_counter()
    params = cal.apply_parameters(scene.params, ARTICLE)
    scene.params = params
    from simulator import simulate

    res = simulate(scene.terrain, scene.releases, params, seed=args.target_seed,
                   n_releases=args.target_events)
    target = cal.target_from_deposits(res.deposits, description="Foj, article parameters")
    t_target = time.perf_counter() - t0

    evaluate = cal.scene_evaluator(scene, target, repetitions=args.repetitions,
                                   seed=args.eval_seed, combine=args.combine,
                                   weights={"fragments_rel": args.weight_fragments,
                                            "cog_m": args.weight_cog})
    article = evaluate(ARTICLE)
    settings = cal.SearchSettings(n_lhs=args.n_lhs, refine=args.refine,
                                  refine_batches=args.refine_batches,
                                  population=args.population,
                                  polish_batches=args.polish_batches,
                                  initial_step=args.initial_step, min_step=args.min_step,
                                  sensitivity_points=args.sensitivity_points,
                                  sensitivity_span=args.sensitivity_span, seed=args.seed)
    ranges = ranges_around(ARTICLE, args.spread)

    def progress(i, h):
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{i} evaluations ({h['stage']})")

    out = cal.calibrate(evaluate, ranges, settings, progress=progress)
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    best = out["best_epsilons"]
    stages = {}
    for h in out["history"]:
        stages[h["stage"]] = stages.get(h["stage"], 0) + 1
    search_evals = stages.get("lhs", 0) + stages.get("refine", 0)
    per_eval = out["wall_time_s"] / max(1, out["n_evaluations"])
    no_worse = {k: best[k] <= article[k] for k in cal.EPSILON_CRITERIA}

    print(f"Foj calibration: target {args.target_events} events (seed {args.target_seed}, "
          f"{t_target:.1f} s), {target.fragments:.0f} fragments per event; each set scored on "
          f"{args.repetitions} events of seed {args.eval_seed}")
    print(f"ranges: +-{args.spread:.0%} around the article's values; search seed {args.seed}; "
          f"objective: {args.combine} of the 3 epsilons + {args.weight_fragments:g} x "
          f"fragments_rel + {args.weight_cog:g} x cog_m; {settings}")
    print(f"evaluations: {out['n_evaluations']} ({stages}); search {search_evals}, best at "
          f"#{out['best_index']}; wall time {out['wall_time_s']:.1f} s "
          f"({per_eval:.2f} s per evaluation, one process); thesis grid: 2.56e10 sets")
    print()
    print(f"{'parameter':<10}{'article':>12}{'recovered':>12}{'range':>26}")
    for k in sorted(ARTICLE):
        lo, hi = ranges[k]
        print(f"{k:<10}{ARTICLE[k]:>12.5g}{out['best_parameters'][k]:>12.5g}"
              f"{f'[{lo:.4g}, {hi:.4g}]':>26}")
    print()
    print(f"{'criterion':<20}{'article set':>14}{'recovered':>14}  no worse")
    for k in cal.CRITERIA + ("objective",):
        flag = ("yes" if no_worse[k] else "NO") if k in no_worse else ""
        print(f"{k:<20}{article[k]:>14.5g}{best[k]:>14.5g}  {flag}")
    print(f"{'fragments/event':<20}{article['fragments']:>14.1f}{best['fragments']:>14.1f}"
          f"  (target {target.fragments:.1f})")
    verdict = all(no_worse.values())
    print()
    print("epsilons of the recovered set no worse than the article's: "
          + ("yes" if verdict else "NO"))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(article=article, ranges=ranges, settings=vars(args), result=out,
                           target=target.to_json(), no_worse=no_worse), fh, default=float)
    if args.svg:
        Path(args.svg).write_text(cal.sensitivity_svg(out["sensitivity"]))
    return 0 if verdict else 1


if __name__ == "__main__":
    sys.exit(main())
