"""risk.reach: from control-line crossings to P_f(X/D) and W_f (docs/adr/0004-affected-width.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from risk.analyses.reach import (
    affected_width,
    combine_counts,
    int_keys,
    reach_distribution,
    reach_probability,
    release_reach,
    section_reach_counts,
)

# SimulationResult.crossings, field by field as in docs/simulator-api.md
CROSSING_DTYPE = np.dtype(
    [
        ("line", np.int32),
        ("release", np.int64),
        ("fragment", np.int32),
        ("volume", np.float64),
        ("radius", np.float64),
        ("energy", np.float64),
        ("height", np.float64),
        ("vx", np.float64),
        ("vy", np.float64),
        ("vz", np.float64),
        ("chainage", np.float64),
        ("time", np.float64),
    ]
)


def crossings(*rows: dict) -> np.ndarray:
    """A crossings array; each row gives line, release, fragment, radius, chainage, time."""
    out = np.zeros(len(rows), dtype=CROSSING_DTYPE)
    for i, row in enumerate(rows):
        for name, value in row.items():
            out[name][i] = value
        out["volume"][i] = 4.0 / 3.0 * np.pi * row.get("radius", 0.0) ** 3
    return out


def row(release, fragment, chainage, radius=0.5, line=0, time=1.0):
    return dict(
        line=line, release=release, fragment=fragment, chainage=chainage, radius=radius, time=time
    )


def union_reference(chainages, radii) -> float:
    """Union length by the textbook merge loop."""
    intervals = sorted((c - r, c + r) for c, r in zip(chainages, radii, strict=True))
    total, start, end = 0.0, None, None
    for lo, hi in intervals:
        if start is None or lo > end:
            if start is not None:
                total += end - start
            start, end = lo, hi
        else:
            end = max(end, hi)
    if start is not None:
        total += end - start
    return total


# -- affected_width ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("chainages", "radii", "width"),
    [
        ([], [], 0.0),
        ([12.0], [0.62], 1.24),  # one block: its diameter
        ([0.0, 10.0], [1.0, 1.0], 4.0),  # disjoint
        ([0.0, 1.0], [1.0, 1.0], 3.0),  # overlapping: [-1, 2]
        ([0.0, 1.0], [5.0, 1.0], 10.0),  # nested
        ([0.0, 2.0], [1.0, 1.0], 4.0),  # touching
        ([5.0, 0.0, 2.5], [1.0, 1.0, 0.5], 5.0),  # unsorted; [-1,1] u [2,3] u [4,6]
        ([3.0, 3.0], [0.0, 0.0], 0.0),  # points
        ([-2.0, 40.0], [1.0, 0.25], 2.5),  # negative chainage is not clipped
    ],
)
def test_affected_width_hand_cases(chainages, radii, width):
    assert affected_width(chainages, radii) == pytest.approx(width, abs=1e-12)


def test_affected_width_rejects_bad_input():
    with pytest.raises(ValueError, match="radius"):
        affected_width([0.0], [-0.1])
    with pytest.raises(ValueError, match="finite"):
        affected_width([np.nan], [0.1])
    with pytest.raises(ValueError, match="length"):
        affected_width([0.0, 1.0], [0.1])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-100, 100, allow_nan=False), st.floats(0, 10, allow_nan=False)),
        min_size=1,
        max_size=30,
    ),
    st.randoms(use_true_random=False),
)
def test_affected_width_properties(pairs, random):
    chainages, radii = (np.array(v) for v in zip(*pairs, strict=True))
    width = affected_width(chainages, radii)
    assert width == pytest.approx(union_reference(chainages, radii), rel=1e-9, abs=1e-9)
    assert 2 * radii.max() - 1e-9 <= width <= 2 * radii.sum() + 1e-9
    assert width <= (chainages + radii).max() - (chainages - radii).min() + 1e-9
    order = list(range(len(pairs)))
    random.shuffle(order)
    assert affected_width(chainages[order], radii[order]) == pytest.approx(width, abs=1e-9)


# -- per release ------------------------------------------------------------------------------


def example():
    """Releases 100..104 on line 0; noise on line 1 and outside the range.

    100: one fragment (r 0.5 at 10 m)               -> f = 1, W = 1.0
    101: nothing                                    -> f = 0
    102: fragments 0, 3, 7; 3 crosses twice, its
         first crossing (t = 2) at 30 m               -> f = 3, W = [9,11] u [29,31] u [30.5,31.5]
                                                        = 2 + 2.5 = 4.5
    103: fragments 1, 2 overlapping at 50 / 50.5     -> f = 2, W = [49.5,50.5] u [50,51] = 1.5
    104: nothing on line 0 (one crossing on line 1) -> f = 0
    """
    return crossings(
        row(100, 0, 10.0),
        row(102, 0, 10.0, radius=1.0),
        row(102, 3, 60.0, radius=1.0, time=5.0),  # second crossing of fragment 3: ignored
        row(102, 3, 30.0, radius=1.0, time=2.0),  # its first crossing
        row(102, 7, 31.0, radius=0.5),
        row(103, 1, 50.0),
        row(103, 2, 50.5),
        row(104, 0, 20.0, line=1),
        row(102, 9, 80.0, line=1),  # another line: not fragment of line 0
        row(99, 0, 20.0),  # outside the range
        row(105, 0, 20.0),  # outside the range
    )


def test_release_reach_counts_fragments_once_and_unions_widths():
    n_fragments, width = release_reach(example(), line=0, release_start=100, n_releases=5)
    assert n_fragments.tolist() == [1, 0, 3, 2, 0]
    assert width == pytest.approx([1.0, 0.0, 4.5, 1.5, 0.0])


def test_first_crossing_is_by_time_not_by_row_order():
    later_first = crossings(row(0, 0, 50.0, time=9.0), row(0, 0, 5.0, time=1.0))
    earlier_first = later_first[::-1].copy()
    for rows in (later_first, earlier_first):
        n_fragments, width = release_reach(rows, 0, 0, 1)
        assert n_fragments.tolist() == [1]
        assert width.tolist() == [1.0]
    # the chainage used is the first one: with another fragment at 5.2 the union overlaps
    rows = np.concatenate([later_first, crossings(row(0, 1, 5.2))])
    _, width = release_reach(rows, 0, 0, 1)
    assert width[0] == pytest.approx(1.2)


def test_section_reach_counts_example():
    counts, width_sums = section_reach_counts(example(), 0, 100, 5)
    assert counts == {0: 2, 1: 1, 2: 1, 3: 1}
    assert width_sums == pytest.approx({0: 0.0, 1: 1.0, 2: 1.5, 3: 4.5})
    assert all(isinstance(f, int) for f in counts)
    assert sum(counts.values()) == 5


def test_section_reach_counts_of_other_line_and_empty():
    counts, width_sums = section_reach_counts(example(), 1, 100, 5)
    assert counts == {0: 3, 1: 2}
    assert width_sums == pytest.approx({0: 0.0, 1: 2.0})
    empty = np.zeros(0, dtype=CROSSING_DTYPE)
    assert section_reach_counts(empty, 0, 0, 7) == ({0: 7}, {0: 0.0})


def test_crossings_without_time_use_row_order():
    rows = example()
    names = [n for n in rows.dtype.names if n != "time"]
    no_time = np.zeros(rows.size, dtype=[(n, rows.dtype[n]) for n in names])
    for n in names:
        no_time[n] = rows[n]
    counts, width_sums = section_reach_counts(no_time, 0, 100, 5)
    assert counts == {0: 2, 1: 1, 2: 1, 3: 1}
    # without time, fragment 3's first row (at 60 m) is its first crossing
    assert width_sums[3] == pytest.approx(5.0)  # [9, 11] u [59, 61] u [30.5, 31.5]


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="chainage"):
        section_reach_counts(np.zeros(1, dtype=[("line", "i4"), ("release", "i8")]), 0, 0, 1)
    with pytest.raises(ValueError, match="n_releases"):
        section_reach_counts(example(), 0, 0, 0)
    with pytest.raises(ValueError, match="release_start"):
        section_reach_counts(example(), 0, -1, 3)


# -- chunks ------------------------------------------------------------------------------------


def random_crossings(seed: int, n_releases: int, n_lines: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = []
    for release in range(n_releases):
        for fragment in range(rng.integers(0, 8)):
            for _ in range(rng.integers(1, 3)):  # some fragments cross twice
                rows.append(
                    row(
                        release,
                        fragment,
                        chainage=rng.uniform(0, 40),
                        radius=rng.uniform(0.05, 1.5),
                        line=int(rng.integers(0, n_lines)),
                        time=rng.uniform(0, 30),
                    )
                )
    return crossings(*rows)


@pytest.mark.parametrize("splits", [[0, 37, 100], [0, 1, 2, 50, 99, 100], [0, 100]])
def test_chunk_summaries_add_up_to_the_unchunked_run(splits):
    rows = random_crossings(seed=7, n_releases=100)
    for line in range(3):
        whole = section_reach_counts(rows, line, 0, 100)
        parts = [
            section_reach_counts(rows, line, start, stop - start)
            for start, stop in zip(splits[:-1], splits[1:], strict=True)
        ]
        counts, width_sums = combine_counts(parts)
        assert counts == whole[0]
        assert width_sums == pytest.approx(whole[1], rel=1e-12)
        assert reach_distribution(counts, width_sums)[0] == pytest.approx(
            reach_distribution(*whole)[0], rel=1e-12
        )


def test_chunk_summaries_survive_json():
    rows = random_crossings(seed=3, n_releases=40)
    parts = [section_reach_counts(rows, 0, start, 10) for start in (0, 10, 20, 30)]
    through_json = [tuple(json.loads(json.dumps(part))) for part in parts]
    assert all(isinstance(next(iter(c)), str) for c, _ in through_json)
    assert combine_counts(through_json) == combine_counts(parts)
    counts, width_sums = through_json[0]
    assert reach_distribution(counts, width_sums) == reach_distribution(*parts[0])


def test_reach_distribution():
    counts = {0: 6, 1: 2, 3: 2}
    width_sums = {0: 0.0, 1: 3.0, 3: 20.0}
    distribution, mean_width = reach_distribution(counts, width_sums)
    assert distribution == pytest.approx({0: 0.6, 1: 0.2, 3: 0.2})
    assert mean_width == pytest.approx({0: 0.0, 1: 1.5, 3: 10.0})
    assert reach_probability(distribution) == pytest.approx(0.4)
    assert reach_probability({"0": 0.9, "2": 0.1}) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="no releases"):
        reach_distribution({0: 0}, {0: 0.0})


def test_combine_counts_rejects_inconsistent_parts():
    with pytest.raises(ValueError, match="lacks"):
        combine_counts([({0: 1}, {0: 0.0, 2: 1.0})])
    with pytest.raises(ValueError, match="integers"):
        combine_counts([({0: -1}, {0: 0.0})])


def test_int_keys():
    assert int_keys({"3": "c", "0": "a", 1: "b"}) == {0: "a", 1: "b", 3: "c"}
    assert list(int_keys({np.int64(2): 1.0})) == [2]
    for bad in ({"1.5": 0}, {"a": 0}, {True: 0}, {1.0: 0}):
        with pytest.raises(ValueError, match="integer|number"):
            int_keys(bad)
    with pytest.raises(ValueError, match="twice"):
        int_keys({1: 0.1, "1": 0.2})
