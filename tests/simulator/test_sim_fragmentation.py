"""Fragmentation law (RockGIS reading): volume conservation, degenerate cases, known values."""

import math

import numpy as np
import pytest
import sim_reference as ref
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from simulator import Material
from simulator import _trajectory as K


def _m(**kw):
    return Material(**kw).as_kernel_dict()


def test_foj_first_impact_by_hand():
    # 1.5 m3 block, reflected normal speed 3.6 m/s
    V, vn = 1.5, 3.6
    ekn = 0.5 * 2650 * V * vn * vn
    vols, (r, b, q, na, ia, lmax, df) = K._fragment_volumes(V, ekn, _m(), 8e-6)
    na_h = 0.0031 * ekn**0.7562
    ia_h = 6 * V ** (2 / 3)
    r_h = na_h / (ia_h + na_h)
    b_h = -1.6125 * r_h + 2.4875
    q_h = -0.5125 * r_h + 1.0
    df_h = 3 + math.log(1 - q_h) / math.log(b_h)
    assert (r, b, q, na, ia) == pytest.approx((r_h, b_h, q_h, na_h, ia_h), rel=1e-12)
    assert lmax == pytest.approx(q_h) and df == pytest.approx(df_h, rel=1e-12)
    assert vols[0] == pytest.approx(V * q_h, rel=1e-12)
    n = np.arange(1, len(vols))
    np.testing.assert_allclose(vols[:-1], V * q_h * n ** (-1 / df_h), rtol=1e-12)
    assert vols.sum() == pytest.approx(V, rel=1e-14)
    assert len(vols) >= 2


def test_no_break_below_the_threshold():
    vols, work = K._fragment_volumes(1.0, 10.0, _m(break_ratio=0.5), 1e-4)
    assert len(vols) == 0 and work[0] < 0.5


@pytest.mark.parametrize(
    "kw",
    [
        dict(b1=0.0, b2=1.0),  # b = 1: ln b = 0
        dict(q1=0.0, q2=0.0),  # q = 0: no largest fragment
        dict(q1=0.0, q2=1.0),  # q = 1: the block itself
        dict(b1=0.0, b2=1.2, q1=0.0, q2=0.9),  # D_f < 0
        dict(b1=0.0, b2=50.0, q1=0.0, q2=0.05),  # D_f close to 3: many fragments
        dict(scale_exponent=0.5),
        dict(scale_exponent=3.0),
    ],
)
def test_degenerate_cases_conserve_volume(kw):
    for V in (1e-3, 0.7, 5.0):
        vols, work = K._fragment_volumes(V, 1e6, _m(break_ratio=0.0, **kw), 1e-5)
        assert np.all(np.isfinite(vols)) and np.all(vols > 0)
        if len(vols):
            assert len(vols) >= 2
            assert abs(vols.sum() - V) <= 1e-12 * V


@settings(max_examples=400, deadline=None)
@given(
    V=st.floats(1e-5, 50.0),
    ekn=st.floats(0.0, 1e8),
    b1=st.floats(-5, 5),
    b2=st.floats(-2, 6),
    q1=st.floats(-2, 2),
    q2=st.floats(-0.5, 1.5),
    br=st.floats(0.0, 0.99),
    vmin=st.floats(1e-8, 1e-2),
    s=st.one_of(st.none(), st.floats(0.0, 3.0)),
)
def test_volume_conserved_over_random_impacts(V, ekn, b1, b2, q1, q2, br, vmin, s):
    # At most V / vmin fragments: beyond a million the kernel's list and the Python
    # reference's take gigabytes (V = 6, vmin = 1e-8 made one test process 21 GB).
    assume(V / vmin <= 1e6)
    m = _m(b1=b1, b2=b2, q1=q1, q2=q2, break_ratio=br, scale_exponent=s)
    vols, work = K._fragment_volumes(V, ekn, m, vmin)
    assert not np.any(np.isnan(work[:5]))
    assert np.all(np.isfinite(vols)) and np.all(vols > 0)
    if len(vols):
        assert abs(vols.sum() - V) <= 1e-12 * V
        assert np.all(vols[:-1] >= vmin * (1 - 1e-12))
    # the pure-Python reference agrees exactly
    np.testing.assert_array_equal(vols, np.array(ref.fragment_volumes(V, ekn, m, vmin)))


def test_kernel_run_conserves_volume_per_release():
    from sim_scenes import profile

    from simulator import Releases, SimulationParams, simulate

    t = profile(45.0, 40.0, 40.0, ny=30)
    vols = [0.5, 1.2, 2.0]
    rel = Releases([[3.0, 15.0]], volumes=vols, height=8.0)
    r = simulate(
        t,
        rel,
        SimulationParams(min_fragment_volume=1e-4, tracking="full"),
        fragmentation=True,
        seed=5,
        n_releases=4,
    )
    d = r.deposits
    assert r.stats["breaks"] > 0
    for k in range(4):
        tot = d["volume"][d["release"] == k].sum()
        assert abs(tot - sum(vols)) <= 1e-12 * sum(vols)
    assert np.all(d["volume"] > 0)
    # parents precede children; generations follow the parent chain
    for k in range(4):
        s = d[d["release"] == k]
        assert np.all(s["parent"] < s["fragment"])
        assert np.all((s["generation"] == 0) == (s["parent"] == -1))
