"""The feasibility probe of the calibrated targets (simulator.authume_feasibility): Latin-hypercube
sets judged on all blocks as the report judges a calibrated run, the exact bound on the share of
the box that passes, the re-run of the best sets on independent events, the CLI."""

import json
import math

import numpy as np
import pytest

from simulator import ParameterError
from simulator import authume as A
from simulator import authume_calibration as AC
from simulator import authume_feasibility as AF
from simulator.__main__ import main
from tests.simulator.helpers import synthetic_data, write_data_folder

RANGES = {"kna@2": [12.0, 30.0], "et05@2": [10.0, 400.0], "rolling_friction@1": [0.1, 0.5]}


@pytest.fixture(scope="module")
def data():
    return synthetic_data(12)


@pytest.fixture(scope="module")
def probe(data):
    return AF.feasibility_probe(data, sets=6, events=4, seed=3, probe_seed=2, ranges=RANGES,
                                confirm=2)


# ---- the bound on the passing share of the box ----------------------------------------------
def test_the_share_bound_is_the_exact_one_sided_clopper_pearson_bound():
    """Two closed forms the bisection must hit (k = 0: 1 - 0.05^(1/n); k = n - 1: P(Bin <=
    n - 1) = 1 - p^n, so 0.95^(1/n)), monotone in k and in the confidence."""
    for n in (1, 10, 1000, 8000):
        assert AF.share_upper_bound(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
        assert AF.share_upper_bound(n, n) == 1.0
    for n in (2, 20, 400):
        assert AF.share_upper_bound(n - 1, n) == pytest.approx(0.95 ** (1 / n), rel=1e-9)
    assert AF.share_upper_bound(0, 1000) == pytest.approx(3 / 1000, rel=0.01)  # rule of three
    for k, n in ((1, 20), (5, 40), (16, 8000)):
        assert k / n < AF.share_upper_bound(k, n) < 1.0
    bounds = [AF.share_upper_bound(k, 50) for k in range(51)]
    assert all(a < b for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    assert AF.share_upper_bound(3, 50, conf=0.99) > AF.share_upper_bound(3, 50)


def _coverage(n, p, scale=1.0):
    """Exact P(scale x bound(K, n) >= p) for K ~ Bin(n, p), summed over k."""
    pmf = [math.exp(math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1)
                    + k * math.log(p) + (n - k) * math.log1p(-p)) for k in range(n + 1)]
    return sum(w for k, w in enumerate(pmf)
               if w > 1e-15 and scale * AF.share_upper_bound(k, n) >= p)


@pytest.mark.parametrize("p", [0.004, 0.05, 0.3])
def test_the_share_bound_covers_the_true_share_at_least_95_percent_of_the_time(p):
    """Exact coverage at n = 400 (summed over the binomial, not drawn): at least 95 %
    whatever the share. A bound 10 % too low (0.9 x) covers less than 95 % at the shares
    where the count is not tiny (5 %, 30 %); at 0.4 % (1.6 expected passes) the count's
    discreteness hides a 10 % bias, which the closed forms above then catch."""
    n = 400
    assert _coverage(n, p) >= 0.95
    if p >= 0.05:
        assert _coverage(n, p, scale=0.9) < 0.95


def test_the_share_bound_refuses_impossible_counts():
    for k, n in ((-1, 5), (6, 5), (0, 0)):
        with pytest.raises(ParameterError, match="0 <= k <= n"):
            AF.share_upper_bound(k, n)
    with pytest.raises(ParameterError, match="conf"):
        AF.share_upper_bound(1, 5, conf=1.0)


# ---- the probe ------------------------------------------------------------------------------
def test_each_set_is_judged_as_the_report_judges_that_calibrated_set(data, probe):
    """Set 0 of the probe, written as a calibrated mapping, run through authume_report: the
    same runouts, so the same metrics and verdicts (the probe is not a second way to judge)."""
    e = probe["sets"][0]
    mapping, params = AC.split_calibrated(e["parameters"])
    r = A.authume_report(data, events=4, seed=3, calibrated=mapping, calibrated_params=params,
                         figures=False)
    run = r["runs"]["calibrated"]
    for k in ("p50_error", "spread_ratio", "ks", "crps_m", "lateral_ratio"):
        assert e[k] == pytest.approx(run[k], rel=1e-12), k
    assert e["calibrated"] == run["in_sample_fit"]["calibrated_targets"]
    size = run["size_dependence"]
    assert e["size_rho"] == size["simulated"]["median"]
    assert e["size_consistent"] == size["inside"] and e["size_field_rho"] == size["field"]
    lib = r["runs"]["library"]
    assert probe["library"]["ks"] == pytest.approx(lib["ks"], rel=1e-12)
    # where the set puts its bench stops: the same run, its stops in the field's zones
    from simulator import SimulationParams, materials
    from simulator import authume_metrics as M
    from simulator import authume_zones as Z
    from simulator import calibration as cal

    m = materials.load_mapping(A.DEFAULT_MAPPING)
    field = M.field_summary(data)
    run = A._run(data, cal.apply_parameters(m.apply(SimulationParams(density=A.DENSITY)),
                                            e["parameters"]),
                 m.split_terrain(data.terrain), events=4, seed=3, density=A.DENSITY)
    zones = Z.classify_zones(data.terrain, run["x"], run["y"], field["zone_levels"])
    bench = run["runout"][zones == "bench"]
    assert e["bench_p50"] == (float(np.median(bench)) if bench.size else None)
    fz = Z.classify_zones(data.terrain, data.stops[:, 0], data.stops[:, 1],
                          field["zone_levels"])
    assert probe["field_bench_p50"] == float(np.median(data.field_runout[fz == "bench"]))
    assert probe["library"]["p50_error"] == pytest.approx(lib["p50_error"], rel=1e-12)


def test_the_sets_fill_the_box_and_the_counts_and_score_follow_the_sets(probe):
    sets = probe["sets"]
    assert len(sets) == 6 and probe["settings"]["blocks"] == 12
    for name, (lo, hi) in RANGES.items():
        v = np.array([s["parameters"][name] for s in sets])
        assert np.all((v >= lo) & (v <= hi)), name
        strata = np.floor((v - lo) / (hi - lo) * 6).astype(int)   # a Latin hypercube
        assert sorted(strata) == list(range(6)), name
    for t in ("p50", "spread", "ks", "zones"):
        assert probe["passes"][t] == sum(s["calibrated"][t] for s in sets)
    assert probe["passes"]["all"] == sum(s["passed"] for s in sets)
    assert probe["passes"]["size_consistent"] == sum(bool(s["size_consistent"]) for s in sets)
    assert probe["share_bound"] == AF.share_upper_bound(probe["passes"]["all"], 6)
    for s in sets:
        by_hand = (s["ks"] / 0.15 + abs(s["p50_error"]) / 0.10
                   + abs(math.log(s["spread_ratio"])) / math.log(1.25))
        assert s["score"] == pytest.approx(by_hand, rel=1e-9)
        assert s["passed"] == all(s["calibrated"].values())
        assert 0.0 < sum(s["zones"].values()) <= 1.0 + 1e-12   # the rest: outside the zones


def test_the_best_sets_and_every_pass_run_again_on_other_events(data, probe):
    sets = probe["sets"]
    best = sorted(range(6), key=lambda i: sets[i]["score"])[:2]
    expected = set(best) | {i for i, s in enumerate(sets) if s["passed"]}
    assert {c["index"] for c in probe["confirmed"]} == expected
    for c in probe["confirmed"]:
        assert c["first"] is sets[c["index"]]
        assert c["again"]["ks"] != c["first"]["ks"]         # seed + 1: other events
    # the same call again: bit-identical sets and metrics (deterministic)
    twice = AF.feasibility_probe(data, sets=6, events=4, seed=3, probe_seed=2, ranges=RANGES,
                                 confirm=2)
    assert [s["parameters"] for s in twice["sets"]] == [s["parameters"] for s in sets]
    assert [s["ks"] for s in twice["sets"]] == [s["ks"] for s in sets]
    other = AF.feasibility_probe(data, sets=6, events=4, seed=3, probe_seed=3, ranges=RANGES,
                                 confirm=1)
    assert [s["parameters"] for s in other["sets"]] != [s["parameters"] for s in sets]


def test_every_passing_set_runs_again_even_beyond_the_confirmed_best(data, monkeypatch):
    """The verdicts replaced by one that passes the sets with a KS below the median of the
    probe's (a pure function of the run; the simulation stays real): the passes are counted,
    bounded, every one of them re-run, and with confirm=0 nothing else is."""
    runs = AF.feasibility_probe(data, sets=8, events=2, seed=3, ranges=RANGES, confirm=0)
    cut = float(np.median([s["ks"] for s in runs["sets"]]))
    assert runs["passes"]["all"] == 0 and runs["confirmed"] == []

    def by_ks(metrics):
        ok = metrics["ks"] < cut
        return dict(p50=ok, spread=ok, ks=ok, zones=ok)

    monkeypatch.setattr(AF.M, "calibrated_verdicts", by_ks)
    r = AF.feasibility_probe(data, sets=8, events=2, seed=3, ranges=RANGES, confirm=0)
    passing = {i for i, s in enumerate(r["sets"]) if s["passed"]}
    assert len(passing) == 4 and r["passes"]["all"] == 4
    assert {c["index"] for c in r["confirmed"]} == passing
    assert r["share_bound"] == AF.share_upper_bound(4, 8)
    text = AF.format_feasibility(r)
    assert "all four: 4 of 8" in text and "all four ok" in text
    assert "every passing set and the 0 best by the targets score, again on seed 4" in text


def _entry(ks, p50, spread=True, zones=True):
    ok = dict(p50=abs(p50) <= 0.10, spread=spread, ks=ks <= 0.15, zones=zones)
    return dict(ks=ks, p50_error=p50, calibrated=ok)


def test_the_bench_median_is_none_without_bench_stops(data):
    from simulator import authume_metrics as M

    levels = M.field_summary(data)["zone_levels"]
    x, y = data.release_point                                   # on the slope
    assert AF.bench_p50(data.terrain, [x], [y], [0.0], levels) is None


def test_the_front_is_the_closest_approach_on_each_side():
    entries = [_entry(0.30, 0.02), _entry(0.22, -0.05), _entry(0.12, 0.14),
               _entry(0.10, 0.30), _entry(0.05, 0.01, zones=False), _entry(0.20, 0.0, False)]
    f = AF._front(entries)
    assert f["lowest_ks_where_others_pass"] == 0.22
    assert f["lowest_p50_error_where_others_pass"] == 0.14
    none = AF._front([_entry(0.3, 0.3, zones=False)])
    assert none["lowest_ks_set"] is None and none["lowest_p50_set"] is None


def test_bad_probe_settings_are_refused_before_anything_runs(data):
    for kw, msg in ((dict(sets=0), "sets must be >= 1"), (dict(events=0), "events must be"),
                    (dict(sets=AF.MAX_SETS + 1), "<= 200,000"),
                    (dict(confirm=-1), "confirm must be >= 0"),
                    (dict(ranges={"no_such_field@2": [0, 1]}), "not one"),
                    (dict(ranges={"no_such_param": [0, 1]}), "unknown calibration"),
                    (dict(ranges={"kna@2": [3, 1]}), "low < high")):
        with pytest.raises(ParameterError, match=msg):
            AF.feasibility_probe(data, **{"sets": 2, "events": 1, **kw})


# ---- the command ----------------------------------------------------------------------------
def test_the_cli_writes_the_probe_and_prints_its_bound(data, tmp_path, capsys):
    write_data_folder(tmp_path / "authume", data)
    out = tmp_path / "probe"
    args = ["authume-report", "--data", str(tmp_path / "authume"), "--out", str(out),
            "--events", "2", "--feasibility", "4", "--confirm", "1", "--range",
            "kna@2=15:25"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "Feasibility probe: 4 Latin-hypercube sets of 14 parameters on all 12 blocks" in text
    assert "in sample and a search over the box, not a validation" in text
    assert "field: bench stops p50 " in text and "bench stops p50 " in text.splitlines()[3]
    assert "(one-sided exact 95 % bound; in sample)" in text
    rhos = [s["size_rho"] for s in json.loads((out / "feasibility.json").read_text())["sets"]]
    assert f"the largest simulated median rho {max(rhos):+.2f}" in text
    r = json.loads((out / "feasibility.json").read_text())
    assert r["settings"]["ranges"]["kna@2"] == [15.0, 25.0]
    assert len(r["sets"]) == 4 and (out / "feasibility.txt").read_text().strip() == text.strip()
    bad = tmp_path / "bad"
    assert main([*args[:4], str(bad), "--feasibility", "0"]) == 2
    assert "sets must be >= 1" in capsys.readouterr().err and not bad.exists()
    for other in (["--calibrate"], ["--calibrated", str(out / "x.yaml")], ["--holdout"],
                  ["--cross"]):
        assert main([*args[:4], str(bad), "--feasibility", "2", *other]) == 2
        assert "--feasibility probes the calibration box on its own" in capsys.readouterr().err
        assert not bad.exists()
