"""The held-out halves of the Authume calibration (docs/adr/0016, decision 8): ``holdout_split``
by mass or by field zone, either fold; ``exact_fit_rate``, how often a calibration that
reproduced its half exactly would pass the other half; the two-fold cross-validation."""

import json

import numpy as np
import pytest

from simulator import ParameterError, SimulationParams
from simulator import authume_calibration as AC
from simulator import authume_metrics as M
from simulator.__main__ import main
from tests.simulator.helpers import synthetic_data, write_data_folder


@pytest.fixture(scope="module")
def data():
    return synthetic_data(24)


def _on_axis(runouts, lateral=0.0):
    """Stops (m) at ``runouts`` from the origin along -y, ``lateral`` m across."""
    r = np.asarray(runouts, dtype=np.float64)
    return np.stack([np.full(r.size, lateral) + np.linspace(-1, 1, r.size), -r], axis=1)


# ---- the splits -----------------------------------------------------------------------------
def test_the_zone_split_keeps_each_zones_share_in_both_halves(data):
    labels = M.field_zone_labels(data, M.field_summary(data))
    cal, held = AC.holdout_split(data, "zone")
    assert sorted([*cal, *held]) == list(range(data.n_blocks))
    for z in set(labels):
        k_cal, k_held = np.sum(labels[cal] == z), np.sum(labels[held] == z)
        assert abs(k_cal - k_held) <= 1, z
    # within a zone, the blocks alternate by mass rank
    for z in set(labels):
        idx = np.flatnonzero(labels == z)
        ranked = idx[np.argsort(data.mass_kg[idx], kind="stable")]
        sides = [int(i in set(cal.tolist())) for i in ranked]
        assert all(a != b for a, b in zip(sides[:-1], sides[1:], strict=True)), z


def test_fold_one_swaps_the_halves_and_bad_splits_are_refused(data):
    for split in AC.SPLITS:
        a, b = AC.holdout_split(data, split, 0)
        b1, a1 = AC.holdout_split(data, split, 1)
        np.testing.assert_array_equal(a, a1)
        np.testing.assert_array_equal(b, b1)
    np.testing.assert_array_equal(AC.holdout_split(data)[0], AC.holdout_split(data, "mass")[0])
    with pytest.raises(ParameterError, match="split must be one of"):
        AC.holdout_split(data, "runout")
    with pytest.raises(ParameterError, match="fold must be 0 or 1"):
        AC.holdout_split(data, "mass", 2)


# ---- how far apart two halves are -----------------------------------------------------------
def test_two_copies_of_one_two_cluster_sample_pass_with_the_plain_bootstrap():
    """The halves are the same stops (a bench cluster and a floor cluster, the shape a
    Silverman kernel of the pooled runouts would blur): an exact fit passes nearly always."""
    rng = np.random.default_rng(3)
    r = np.r_[rng.uniform(38, 42, 10), rng.uniform(46, 66, 10)]
    one = _on_axis(r) + rng.normal(0, 2.0, (20, 2)) * [1, 0]
    stops = np.r_[one, one]
    c = M.exact_fit_rate(stops, (0.0, 0.0), np.arange(20), np.arange(20, 40), replicates=200)
    assert c["p50"] > 0.9 and c["ks"] > 0.9 and c["spread"] > 0.9 and c["all"] > 0.8
    assert c["fitted"] == 20 and c["held"] == 20 and c["m"] == 800 and c["bandwidth_m"] == 0
    for k in ("p50", "spread", "ks", "lateral", "all"):
        assert 0.0 <= c[k] <= 1.0
    assert c["all"] <= min(c[k] for k in ("p50", "spread", "ks", "lateral"))


def test_a_split_of_the_bench_from_the_floor_is_never_passed():
    """All bench stops fitted, all floor stops held out: even an exact reproduction of its
    half misses the held-out median by ~30 %."""
    r = np.r_[np.linspace(38, 42, 20), np.linspace(50, 62, 20)]
    stops = _on_axis(r)
    c = M.exact_fit_rate(stops, (0.0, 0.0), np.arange(20), np.arange(20, 40), replicates=100)
    assert c["p50"] == 0.0 and c["ks"] == 0.0 and c["all"] == 0.0


def test_the_median_rate_is_a_probability_at_the_boundary():
    """The fitted half's median sits exactly on the +15 % bound of the held-out median and
    the smoothed draws (a unimodal half, h = 0.5 m) put the simulated median on either side
    of it alike: the rate is 1/2. 2,000 replicates: sd 1.1 %; a rate 10 % off (0.45 or
    0.55) lies 4.5 sd outside the window."""
    held_r = np.r_[np.linspace(36, 39.5, 10), np.linspace(40.5, 44, 10)]      # median 40
    fit_r = 46.0 + np.linspace(-2.0, 2.0, 21)                                   # median 46
    stops = np.r_[_on_axis(fit_r), _on_axis(held_r)]
    c = M.exact_fit_rate(stops, (0.0, 0.0), np.arange(21), np.arange(21, 41), replicates=2000,
                         seed=4, bandwidth=0.5)
    assert 0.5 - 0.035 <= c["p50"] <= 0.5 + 0.035
    # the same at the -15 % side is a pass nearly always
    c2 = M.exact_fit_rate(stops, (0.0, 0.0), np.arange(21, 41), np.arange(21), replicates=100)
    assert c2["p50"] == 1.0


def test_the_shrunk_bootstrap_keeps_each_axiss_mean_and_variance():
    rng = np.random.default_rng(0)
    pts = np.c_[np.r_[rng.normal(40, 1.5, 15), rng.normal(55, 6, 15)], rng.normal(0, 5, 30)]
    for h in (0.0, 4.0):
        draw = M.shrunk_bootstrap(pts, 200_000, h, np.random.default_rng(1))
        np.testing.assert_allclose(draw.mean(axis=0), pts.mean(axis=0), atol=0.05)
        np.testing.assert_allclose(draw.std(axis=0), pts.std(axis=0), rtol=0.01)
    plain = M.shrunk_bootstrap(pts, 1000, 0.0, np.random.default_rng(2))
    assert set(map(tuple, plain)) <= set(map(tuple, pts))       # h = 0: the points themselves


def test_the_rate_is_seeded_and_checks_its_input():
    stops = _on_axis(np.linspace(30, 60, 12))
    fit, held = np.arange(0, 12, 2), np.arange(1, 12, 2)
    a = M.exact_fit_rate(stops, (0.0, 0.0), fit, held, replicates=20, seed=1)
    assert a == M.exact_fit_rate(stops, (0.0, 0.0), fit, held, replicates=20, seed=1)
    bad = [dict(fitted=[0], held=held), dict(fitted=fit, held=held, replicates=0),
           dict(fitted=fit, held=[1, 3, 4]), dict(fitted=fit, held=[1, 3, 12]),
           dict(fitted=[-1, 0, 2], held=held), dict(fitted=fit, held=held, m=1),
           dict(fitted=fit, held=held, bandwidth=-1.0)]
    for kw in bad:
        with pytest.raises(ParameterError, match="exact_fit_rate needs"):
            M.exact_fit_rate(stops, (0.0, 0.0), **kw)
    flat = np.r_[stops[:6], np.tile(stops[6], (6, 1))]
    with pytest.raises(ParameterError, match="need a spread"):
        M.exact_fit_rate(flat, (0.0, 0.0), np.arange(6), np.arange(6, 12))


# ---- the command ----------------------------------------------------------------------------
def test_cli_zone_split_fold_one_reports_how_far_apart_its_halves_are(data, tmp_path, capsys):
    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    out = tmp_path / "report"
    args = ["authume-report", "--data", str(folder), "--out", str(out), "--events", "2",
            "--calibrate", "--holdout", "--split", "zone", "--fold", "1", "--objective",
            "targets", "--repetitions", "2",
            "--n-lhs", "3", "--refine-batches", "0", "--range", "kna@2=15:25", "--no-figures"]
    assert main(args) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "calibration.json").read_text())
    fitted, held = AC.holdout_split(data, "zone", 1)
    assert summary["blocks"] == fitted.tolist() and summary["held_out"] == held.tolist()
    assert summary["split"] == {"by": "zone", "fold": 1}
    assert summary["objective"] == "targets"
    best = summary["best_errors"]
    assert best["objective"] == pytest.approx(best["ks"] / 0.15 + best["p50_rel"] / 0.10
                                              + best["spread_log"] / np.log(1.25))
    assert (f"targets: library {summary['library_errors']['objective']:.4f} -> calibrated "
            f"{best['objective']:.4f}") in text
    rate = summary["held_out_validation"]["exact_fit"]
    assert rate["fitted"] == len(fitted) and rate["held"] == len(held)
    assert rate["m"] == 2 * len(held)
    from simulator import authume as A

    d = A.load_authume(folder)
    expect = M.exact_fit_rate(d.stops, d.release_point, fitted, held, m=2 * len(held))
    assert rate == pytest.approx(expect)
    assert (f"split by zone, fold 1: a calibration that reproduced its {len(fitted)} blocks "
            f"exactly would pass these {len(held)} {100 * rate['all']:.0f} % of the time"
            ) in text


# ---- the two-fold cross-validation ------------------------------------------------------------
def test_a_set_that_copies_its_half_fails_each_fold_but_passes_the_pool():
    """Why the pool's distribution verdicts are not a validation (docs/adr/0016, decision 8):
    two 'calibrations' that copy their own half exactly (bench stops in one, floor stops in
    the other) fail the other half every time, yet their pool, judged against both halves,
    is the field itself and passes."""
    r = np.r_[np.linspace(38, 42, 20), np.linspace(50, 62, 20)]
    stops = _on_axis(r)
    a, b = np.arange(20), np.arange(20, 40)
    for fit, held in ((a, b), (b, a)):
        assert M.exact_fit_rate(stops, (0.0, 0.0), fit, held, replicates=50)["all"] == 0.0
    twice = np.r_[stops, stops]          # the pool of both copies against all the stops
    pool = M.exact_fit_rate(twice, (0.0, 0.0), np.arange(40), np.arange(40, 80),
                            replicates=50)
    assert pool["p50"] == 1.0 and pool["ks"] == 1.0 and pool["all"] > 0.9


def test_an_infinite_spread_error_does_not_poison_an_objective_that_ignores_it(data):
    """Every simulated stop alike: ``spread_log`` is infinite; the CRPS objective stays finite
    (0 x inf would be NaN) and the targets objective is infinite."""
    from simulator import authume as A
    from simulator import calibration as cal
    from simulator.calibration.objective import distribution_errors
    from simulator.result import DEPOSIT_DTYPE

    target = A.calibration_target(data)
    n, events = data.n_blocks, 3
    dep = np.zeros(n * events, dtype=DEPOSIT_DTYPE)
    dep["release"] = np.repeat(np.arange(events), n)
    dep["fragment"] = np.tile(np.arange(n), events)
    dep["volume"] = np.tile(data.volumes(), events)
    dep["weight"] = 1.0
    dep["x"], dep["y"] = data.release_point[0], data.release_point[1] - 40.0
    dep["runout"] = 40.0
    crps = cal.score(dep, target, AC.OBJECTIVES["crps_m"])
    assert crps["spread_log"] == np.inf and np.isfinite(crps["objective"])
    assert crps["objective"] == crps["crps_m"]
    assert cal.score(dep, target, AC.OBJECTIVES["targets"])["objective"] == np.inf
    flat = np.full(n, 40.0)
    with pytest.raises(ParameterError, match="need a median above 0 and a spread"):
        distribution_errors(dep, flat)


def test_cli_cross_validation_judges_each_half_with_the_other_halfs_set(data, tmp_path, capsys):
    from simulator import authume as A

    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    out = tmp_path / "cv"
    args = ["authume-report", "--data", str(folder), "--out", str(out), "--events", "3",
            "--calibrate", "--cross", "--repetitions", "2", "--n-lhs", "8",
            "--refine-batches", "0", "--range", "kna@2=15:25", "--no-figures"]
    assert main(args) == 0
    text = capsys.readouterr().out
    result = json.loads((out / "cross_validation.json").read_text())
    d = A.load_authume(folder)
    f0, f1 = result["folds"]
    assert (f0["blocks"], f0["held_out"]) == tuple(h.tolist() for h in AC.holdout_split(d))
    assert f1["blocks"] == f0["held_out"] and f1["held_out"] == f0["blocks"]
    # the validation: each fold's held-out half judged with its own set, seed + fold
    for f in (f0, f1):
        held = AC.holdout_report(d, f["held_out"], f["mapping"], f["calibrated_params"],
                                 events=3, seed=1 + f["fold"], figures=False)
        run = held["runs"]["calibrated"]
        v = f["held_out_validation"]
        assert v["verdict"] == run["held_out_validation"]["uncalibrated_targets"]
        assert v["metrics"]["crps_m"] == pytest.approx(run["crps_m"], rel=1e-12)
        assert v["perfect_model"] == held["perfect_model"]["uncalibrated"]
        assert v["exact_fit"]["held"] == len(f["held_out"])
    passed = [all(f["held_out_validation"]["verdict"].values()) for f in (f0, f1)]
    assert result["validation"]["folds_passed"] == sum(passed)
    # the pool: every block with the set calibrated on the other half; its mean CRPS per
    # block is the two held-out halves' (a block paired with another's ensemble changes it)
    pool = result["report"]["runs"][A.CROSS_VALIDATED]
    assert pool["pooled_out_of_fold"]["blocks"] == d.n_blocks and pool["pit"]["n"] == d.n_blocks
    crps = sum(f["held_out_validation"]["metrics"]["crps_m"] * len(f["held_out"])
               for f in (f0, f1)) / d.n_blocks
    assert pool["crps_m"] == pytest.approx(crps, rel=1e-9)
    assert "its distribution verdicts are not" in text
    assert "calibrated targets (pooled; not a validation)" in text
    assert f"VALIDATION, both folds: {sum(passed)} of 2 pass" in text
    assert (out / "report_cross.txt").read_text() == text.rstrip("\n")
    half = A._run(d.subset(f0["held_out"]), SimulationParams(), d.terrain, events=2, seed=1,
                  density=2650.0)
    with pytest.raises(ParameterError, match="cover every block once"):
        A.pooled_run(d, [(np.asarray(f0["held_out"]), half)], M.field_summary(d))


def test_each_half_is_simulated_with_the_set_calibrated_on_the_other(data, tmp_path):
    """A runner that gives each fold its own set (kna@2 15 or 25 by the half it saw): each
    fold's held-out verdict and the pool use the set of the fold that did NOT see them."""
    from simulator import authume as A

    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    d = A.load_authume(folder)
    first_half = AC.holdout_split(d)[0]

    def runner(scene, target, ranges, settings, weights, repetitions, eval_seed):
        saw_fold0 = len(target.block_runouts) == len(first_half) and np.allclose(
            target.block_runouts, d.subset(first_half).field_runout)
        best = {"kna@2": 15.0 if saw_fold0 else 25.0}
        return dict(best_parameters=best, best_epsilons={"crps_m": 1.0, "objective": 1.0},
                    n_evaluations=1, wall_time_s=0.0, history=[]), "test runner"

    r = AC.run_cross_validation(d, folder, tmp_path / "cv", events=3, seed=1,
                                ranges={"kna@2": [12.0, 30.0]}, runner=runner)
    f0, f1 = r["folds"]
    assert f0["best_parameters"] == {"kna@2": 15.0} and f1["best_parameters"] == {"kna@2": 25.0}
    for f, other in ((f0, f1), (f1, f0)):
        own = AC.holdout_report(d, f["held_out"], f["mapping"], None, events=3,
                                seed=1 + f["fold"], figures=False)["runs"]["calibrated"]
        swapped = AC.holdout_report(d, f["held_out"], other["mapping"], None, events=3,
                                    seed=1 + f["fold"], figures=False)["runs"]["calibrated"]
        assert f["held_out_validation"]["metrics"]["crps_m"] == pytest.approx(own["crps_m"])
        assert own["crps_m"] != pytest.approx(swapped["crps_m"], rel=1e-6)
