"""Same seed, same bits, whatever the split into chunks."""

import pytest
from sim_scenes import profile

from simulator import ControlLine, Fence, Releases, SimulationParams, merge_results, simulate


def _scene():
    t = profile(40.0, 50.0, 50.0, ny=40)
    rel = Releases(
        [[3.0, 15.0], [4.0, 25.0], [2.5, 20.0]],
        volumes=[0.8, 1.5],
        height=2.0,
        velocity=(1.0, 0.0, 0.0),
    )
    lines = [ControlLine([[30.0, 0.5], [30.0, 39.5]]), ControlLine([[60.0, 0.5], [60.0, 39.5]])]
    fences = [Fence([[70.0, 0.5], [70.0, 39.5]], height=2.0, capacity_kj=100.0)]
    p = SimulationParams(min_fragment_volume=1e-3)
    return t, rel, p, lines, fences


def _assert_same(a, b):
    for name in ("deposits", "crossings", "fence_events"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and len(x) == len(y), name
        assert x.tobytes() == y.tobytes(), name
    assert a.rasters.keys() == b.rasters.keys()
    for k in a.rasters:
        assert a.rasters[k].dtype == b.rasters[k].dtype
        assert a.rasters[k].tobytes() == b.rasters[k].tobytes(), k
    assert a.n_releases == b.n_releases and a.release_start == b.release_start
    assert a.summary()["runout_m"] == b.summary()["runout_m"]


@pytest.mark.parametrize("split", [[7], [1, 6], [3, 2, 2]])
def test_chunked_equals_unchunked(split):
    t, rel, p, lines, fences = _scene()
    kw = dict(fences=fences, control_lines=lines, fragmentation=True, seed=2024)
    full = simulate(t, rel, p, release_start=0, n_releases=7, **kw)
    assert full.stats["breaks"] > 0 and len(full.crossings) > 0
    parts, start = [], 0
    for n in split:
        parts.append(simulate(t, rel, p, release_start=start, n_releases=n, **kw))
        start += n
    merged = merge_results(parts[::-1])  # any order
    _assert_same(full, merged)


def test_same_seed_same_bits_different_seed_differs():
    t, rel, p, lines, fences = _scene()
    a = simulate(t, rel, p, control_lines=lines, seed=9, n_releases=4)
    b = simulate(t, rel, p, control_lines=lines, seed=9, n_releases=4)
    c = simulate(t, rel, p, control_lines=lines, seed=10, n_releases=4)
    _assert_same(a, b)
    assert a.deposits.tobytes() != c.deposits.tobytes()


def test_a_release_does_not_depend_on_its_neighbours():
    t, rel, p, lines, fences = _scene()
    whole = simulate(t, rel, p, seed=5, n_releases=6)
    alone = simulate(t, rel, p, seed=5, release_start=4, n_releases=1)
    d = whole.deposits[whole.deposits["release"] == 4]
    assert d.tobytes() == alone.deposits.tobytes()


def test_merge_rejects_gaps():
    t, rel, p, lines, fences = _scene()
    a = simulate(t, rel, p, seed=5, release_start=0, n_releases=1)
    b = simulate(t, rel, p, seed=5, release_start=2, n_releases=1)
    with pytest.raises(ValueError, match="adjacent"):
        merge_results([a, b])


def test_trajectories_do_not_change_results():
    t, rel, p, lines, fences = _scene()
    a = simulate(t, rel, p, seed=5, n_releases=3)
    b = simulate(t, rel, p, seed=5, n_releases=3, keep_trajectories=3)
    assert a.deposits.tobytes() == b.deposits.tobytes()
    assert len(b.trajectories) == len(b.trajectory_ids) > 0
    assert all(tr.shape[1] == 3 and len(tr) >= 1 for tr in b.trajectories)


def test_trajectories_of_the_first_fragments_only_are_the_same_polylines():
    # keep_fragments: the kernel records the fragments with an id below it, and only them;
    # their polylines are those of the run that kept every fragment, and nothing else moves
    t, rel, p, lines, fences = _scene()
    kw = dict(fragmentation=True, seed=5, n_releases=3, keep_trajectories=3)
    every = simulate(t, rel, p, control_lines=lines, fences=fences, **kw)
    first = simulate(t, rel, p, control_lines=lines, fences=fences, keep_fragments=4, **kw)
    _assert_same(every, first)
    ids_every = [tuple(i) for i in every.trajectory_ids]
    ids_first = [tuple(i) for i in first.trajectory_ids]
    assert ids_first == [i for i in ids_every if i[1] < 4]
    assert 0 < len(ids_first) < len(ids_every)  # the scene breaks blocks: some were left out
    kept = dict(zip(ids_every, every.trajectories, strict=True))
    for key, polyline in zip(ids_first, first.trajectories, strict=True):
        assert polyline.tobytes() == kept[key].tobytes()


@pytest.mark.parametrize("bad", [-1, 2.5, True, "4"])
def test_a_bad_keep_fragments_is_refused(bad):
    from simulator import ParameterError

    t, rel, p, lines, fences = _scene()
    with pytest.raises(ParameterError, match="keep_fragments"):
        simulate(t, rel, p, seed=5, n_releases=1, keep_trajectories=1, keep_fragments=bad)


def test_every_block_has_its_own_stream_common_random_numbers():
    """A block's fate does not change the random draws of the other blocks of its release
    (each flies on its own stream): with the first block smaller, so bouncing differently, the
    second block lands exactly where it did."""
    t, rel, p, lines, fences = _scene()
    a = simulate(t, rel, p, fragmentation=False, seed=3, n_releases=4)
    other = Releases(
        [[3.0, 15.0], [4.0, 25.0], [2.5, 20.0]],
        volumes=[0.3, 1.5],  # the first block smaller
        height=2.0,
        velocity=(1.0, 0.0, 0.0),
    )
    b = simulate(t, other, p, fragmentation=False, seed=3, n_releases=4)
    # with one stream per release (before ADR 0007) the second block's draws moved with the
    # first's number of impacts: four releases make a coincidence of all four unlikely
    for release in range(4):
        rows_a = a.deposits[a.deposits["release"] == release]
        rows_b = b.deposits[b.deposits["release"] == release]
        assert (
            rows_a[rows_a["fragment"] == 0].tobytes() != rows_b[rows_b["fragment"] == 0].tobytes()
        )
        assert (
            rows_a[rows_a["fragment"] == 1].tobytes() == rows_b[rows_b["fragment"] == 1].tobytes()
        )


def test_a_break_into_too_many_fragments_is_refused_before_the_kernel():
    # V / min_fragment_volume above MAX_FRAGMENTS_PER_BREAK: a clear error, not an
    # allocation of gigabytes; without fragmentation the same block flies
    from simulator import MAX_FRAGMENTS_PER_BREAK, ParameterError

    t, _, _, _, _ = _scene()
    rel = Releases([[3.0, 15.0]], volumes=[6000.0], height=2.0)
    p = SimulationParams(min_fragment_volume=1e-7)
    assert 6000.0 / 1e-7 > MAX_FRAGMENTS_PER_BREAK
    with pytest.raises(ParameterError, match="min_fragment_volume to at least 6e-07"):
        simulate(t, rel, p, fragmentation=True, seed=1, n_releases=1)
    assert len(simulate(t, rel, p, fragmentation=False, seed=1, n_releases=1).deposits) == 1
