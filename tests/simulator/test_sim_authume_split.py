"""The held-out halves of the Authume calibration and their ceiling (docs/adr/0016, decision 8):
``holdout_split`` by mass or by field zone, either fold, and ``split_ceiling``, the rate at
which a calibration that reproduced its half exactly passes the held-out targets."""

import json

import numpy as np
import pytest

from simulator import ParameterError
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


# ---- the ceiling ----------------------------------------------------------------------------
def test_halves_from_one_distribution_have_a_high_ceiling():
    rng = np.random.default_rng(3)
    r = np.r_[rng.uniform(38, 42, 40), rng.uniform(46, 66, 40)]
    stops = _on_axis(r) + rng.normal(0, 2.0, (80, 2)) * [1, 0]
    order = np.argsort(r)
    fitted, held = order[0::2], order[1::2]
    c = M.split_ceiling(stops, (0.0, 0.0), fitted, held, replicates=200)
    assert c["p50"] > 0.9 and c["ks"] > 0.9 and c["all"] > 0.6
    assert c["fitted"] == 40 and c["held"] == 40 and c["m"] == 1600
    for k in ("p50", "spread", "ks", "lateral", "all"):
        assert 0.0 <= c[k] <= 1.0
    assert c["all"] <= min(c[k] for k in ("p50", "spread", "ks", "lateral"))


def test_a_split_of_the_bench_from_the_floor_has_a_ceiling_near_zero():
    """All bench stops fitted, all floor stops held out: even an exact reproduction of its
    half misses the held-out median by ~30 %."""
    r = np.r_[np.linspace(38, 42, 20), np.linspace(50, 62, 20)]
    stops = _on_axis(r)
    c = M.split_ceiling(stops, (0.0, 0.0), np.arange(20), np.arange(20, 40), replicates=100)
    assert c["p50"] == 0.0 and c["ks"] == 0.0 and c["all"] == 0.0


def test_the_ceiling_of_the_median_is_a_probability_at_the_boundary():
    """The fitted half's median sits exactly on the +15 % bound of the held-out median: a
    calibration reproducing it passes half the time. 400 replicates: sd 2.5 %; an estimator
    10 % off (0.45 or 0.55) is caught at 2 sd."""
    held_r = np.r_[np.linspace(36, 39.5, 10), np.linspace(40.5, 44, 10)]      # median 40
    fit_r = 46.0 + np.linspace(-2.0, 2.0, 21)                                   # median 46
    stops = np.r_[_on_axis(fit_r), _on_axis(held_r)]
    fitted, held = np.arange(21), np.arange(21, 41)
    c = M.split_ceiling(stops, (0.0, 0.0), fitted, held, replicates=400, seed=4)
    assert 0.5 - 0.05 <= c["p50"] <= 0.5 + 0.05
    # the same at the -15 % side is a pass nearly always
    c2 = M.split_ceiling(stops, (0.0, 0.0), np.arange(21, 41), np.arange(21), replicates=100)
    assert c2["p50"] == 1.0


def test_the_ceiling_is_seeded_and_checks_its_input():
    stops = _on_axis(np.linspace(30, 60, 12))
    a = M.split_ceiling(stops, (0.0, 0.0), np.arange(0, 12, 2), np.arange(1, 12, 2),
                        replicates=20, seed=1)
    assert a == M.split_ceiling(stops, (0.0, 0.0), np.arange(0, 12, 2), np.arange(1, 12, 2),
                                replicates=20, seed=1)
    with pytest.raises(ParameterError, match="split_ceiling needs"):
        M.split_ceiling(stops, (0.0, 0.0), [0], np.arange(1, 12))
    with pytest.raises(ParameterError, match="split_ceiling needs"):
        M.split_ceiling(stops, (0.0, 0.0), np.arange(6), np.arange(6, 12), replicates=0)


# ---- the command ----------------------------------------------------------------------------
def test_cli_zone_split_fold_one_reports_its_ceiling(data, tmp_path, capsys):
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
    ceiling = summary["held_out_validation"]["ceiling"]
    assert ceiling["fitted"] == len(fitted) and ceiling["held"] == len(held)
    assert ceiling["m"] == 2 * len(held)
    from simulator import authume as A

    d = A.load_authume(folder)
    expect = M.split_ceiling(d.stops, d.release_point, fitted, held, m=2 * len(held))
    assert ceiling == pytest.approx(expect)
    assert (f"split by zone, fold 1: a calibration that reproduced its {len(fitted)} blocks "
            f"exactly would pass these {len(held)} {100 * ceiling['all']:.0f} % of the time"
            ) in text
