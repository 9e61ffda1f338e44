"""The Foj quarry validation (thesis 3.2; Matas et al. 2020, sections 3-5).

``python -m simulator foj-report --events 100`` runs the rebuilt scene
(``simulator/scenes/foj.yaml``) with one seed, one event per release, and prints our fragment
count, largest fragment and maximum runout per event (median / min / max over events) next to
the field values and those of the authors' code (RockGIS).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from simulator.scene import load_scene

FIELD = dict(fragments=1242, largest_m3=2.03, max_runout_m=35.2)
ROCKGIS_ARTICLE = dict(largest_m3=1.53, mean_largest_m3=1.28, mean_max_runout_m=38.9)
ROCKGIS_REBUILT = dict(fragments=(1315, 1330), largest_m3=(1.28, 1.48), max_runout_m=(19, 21))
EXPECTED = dict(fragments=(620, 2500), largest_m3=(1.0, 2.3), max_runout_m=(15, 45))


def foj_events(events=100, seed=None, break_ratio=None, scene="foj", progress=None, **mat):
    """Run ``events`` Foj events; returns (per-event dict of arrays, result, seconds)."""
    sc = load_scene(scene)
    if break_ratio is not None or mat:
        kw = dict(mat)
        if break_ratio is not None:
            kw["break_ratio"] = break_ratio
        sc.params.default_material = dataclasses.replace(sc.params.default_material, **kw)
    t0 = time.perf_counter()
    res = sc.simulate(
        n_releases=events, seed=sc.run.get("seed", 0) if seed is None else seed, progress=progress
    )
    secs = time.perf_counter() - t0
    d = res.deposits
    rel = d["release"] - res.release_start
    count = np.bincount(rel, minlength=events)
    largest = np.full(events, np.nan)
    runout = np.full(events, np.nan)
    np.fmax.at(largest, rel, d["volume"])
    np.fmax.at(runout, rel, d["runout"])
    median_runout = np.array([np.median(d["runout"][rel == k]) for k in range(events)])
    return (
        dict(
            fragments=count, largest_m3=largest, max_runout_m=runout, median_runout_m=median_runout
        ),
        res,
        secs,
        sc,
    )


def foj_report(events=100, seed=None, break_ratio=None, scene="foj", progress=None) -> dict:
    """Run and summarise; returns a JSON-able dict (also printed by the CLI)."""
    per, res, secs, sc = foj_events(events, seed, break_ratio, scene, progress)
    rows = {}
    for k, v in per.items():
        rows[k] = dict(
            median=float(np.median(v)),
            min=float(np.min(v)),
            max=float(np.max(v)),
            mean=float(np.mean(v)),
        )
    ok = {k: EXPECTED[k][0] <= rows[k]["median"] <= EXPECTED[k][1] for k in EXPECTED}
    return dict(
        events=events,
        seconds=secs,
        break_ratio=sc.params.default_material.break_ratio if break_ratio is None else break_ratio,
        min_fragment_volume=sc.params.min_fragment_volume,
        ours=rows,
        in_range=ok,
        field=FIELD,
        rockgis_article=ROCKGIS_ARTICLE,
        rockgis_rebuilt=ROCKGIS_REBUILT,
        expected=EXPECTED,
        kernel=res.stats,
        generations_max=int(res.deposits["generation"].max()),
        status=res.summary()["status"],
    )


def format_report(r: dict) -> str:
    o = r["ours"]
    lines = [
        f"Foj quarry test: {r['events']} events of 21 blocks, breakage threshold "
        f"{r['break_ratio']}, minimum fragment {r['min_fragment_volume']:g} m3 "
        f"({r['seconds']:.1f} s)",
        "",
        f"{'per event':<24}{'ours median':>12}{'min':>10}{'max':>10}{'field':>10}"
        f"{'RockGIS':>22}{'expected':>12}",
        f"{'fragments':<24}{o['fragments']['median']:>12.0f}{o['fragments']['min']:>10.0f}"
        f"{o['fragments']['max']:>10.0f}{FIELD['fragments']:>10}"
        f"{'1315-1330 (rebuilt)':>22}{'620-2500':>12}",
        f"{'largest fragment (m3)':<24}{o['largest_m3']['median']:>12.2f}"
        f"{o['largest_m3']['min']:>10.2f}{o['largest_m3']['max']:>10.2f}"
        f"{FIELD['largest_m3']:>10.2f}{'1.53; 1.28-1.48 reb.':>22}{'1.0-2.3':>12}",
        f"{'max runout (m)':<24}{o['max_runout_m']['median']:>12.1f}"
        f"{o['max_runout_m']['min']:>10.1f}{o['max_runout_m']['max']:>10.1f}"
        f"{FIELD['max_runout_m']:>10.1f}{'38.9 mean; 19-21 reb.':>22}{'15-45':>12}",
        f"{'median runout (m)':<24}{o['median_runout_m']['median']:>12.1f}"
        f"{o['median_runout_m']['min']:>10.1f}{o['median_runout_m']['max']:>10.1f}",
        "",
        "in range: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in r["in_range"].items()),
        f"fragment end states: {r['status']}; deepest generation {r['generations_max']}",
    ]
    return "\n".join(lines)
