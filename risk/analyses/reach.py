"""From the simulator's control-line crossings to P_f(X/D) and W_f for one trail section.

Pure functions, no Django. The input is the ``crossings`` structured array of a
``simulator.SimulationResult`` (see ``docs/simulator-api.md``): one row per control-line
crossing, with at least the fields ``line`` (int), ``release`` (int, global release index),
``fragment`` (int, index within its release), ``radius`` (m) and ``chainage`` (m along the line
from its first vertex); ``time`` (s since release) is used when present, ``vx``/``vy`` (m/s) by
the oblique width law, ``height`` (m) by the passing-height filter.

Definitions (``docs/adr/0004-affected-width.md``):

- only harmful fragments count: at least the site's harm volume (m3) and, when it crosses,
  at least its harm energy (J); smaller or slower ones never reach anyone (ADR 0010); and,
  with a hit height (``hit_height_m``, default 2 m), only crossings that pass low enough to
  strike a walker: ``height <= hit_height_m``, ``height`` being the height above the ground of
  the block's lowest point (the kernel's contact point, 0 when it rolls);
- a release "reaches" a section with ``f`` fragments when exactly ``f`` distinct fragments of
  that release cross the section's control line; a fragment that crosses the line more than
  once counts once, at its first crossing by time; a crossing of weight w (a particle that
  flew for w fragments, bounded tracking, ADR 0010) counts w, and f is the weights' sum
  rounded to the nearest integer (an integer anyway for fragments flown one by one);
- the exposed strip ``S`` of one release on one section is the length (m) of trail on which a
  walker of width ``l_p`` (the section's ``person_width_m``) is struck: the union of the
  intervals ``[chainage - h, chainage + h]`` of those first crossings, each fragment's own,
  ``h = (r + l_p / 2) / max(|sin theta|, sin theta_min)`` ("oblique", default): the walker's
  body overlaps the block's swept interval, both measured along the trail, theta the angle
  between the fragment's horizontal velocity and the line at the crossing, theta_min =
  ``MIN_CROSSING_ANGLE_DEG``. Fragments that hit the same stretch are not counted twice, and
  each separate fragment widens the strip by its own ``l_p / sin theta``;
- the affected width ``W`` stored and used by Eq. 4.23 is ``S - l_p``, so that Eq. 4.23's
  ``W + l_p`` is the strip ``S`` exactly (one block crossing square: ``W = 2r``, the thesis's);
  under "thesis" ``W`` is the union of ``[chainage - r, chainage + r]`` and the strip the
  thesis's ``W + l_p`` (one ``l_p`` per event, whatever the fragments and the angle);
- ``W_f`` is the mean of ``W`` over the releases with exactly ``f`` fragments reaching.

The per-chunk summaries (``counts``, ``width_sums``) are plain sums over releases, so they add
over chunks: any split of the releases into chunks gives the same ``P_f`` and ``W_f``.
Dictionaries have ``int`` keys; JSON turns them into strings, so every function here accepts
``str`` keys too (see :func:`int_keys`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MIN_CROSSING_ANGLE_DEG",
    "REQUIRED_CROSSING_FIELDS",
    "WIDTH_LAWS",
    "affected_width",
    "crossing_sine",
    "strip_half_widths",
    "ENERGY_VULNERABILITY_KJ",
    "energy_vulnerability",
    "lethal_width",
    "section_lethality_sums",
    "combine_counts",
    "harmful",
    "int_keys",
    "reach_distribution",
    "reach_probability",
    "release_reach",
    "section_reach_counts",
]

_INTEGER = re.compile(r"\s*-?[0-9]+\s*")

REQUIRED_CROSSING_FIELDS = ("line", "release", "fragment", "radius", "chainage")
#: "oblique": a crossing sweeps 2r / max(|sin theta|, sin theta_min); "thesis": 2r.
WIDTH_LAWS = ("oblique", "thesis")
#: deg; below it a grazing block would sweep an unbounded length: 10 deg caps the sweep at
#: 2r / sin 10 deg = 11.5 r (ADR 0004).
MIN_CROSSING_ANGLE_DEG = 10.0
#: The energy vulnerability law of a person in the open struck by one fragment: (lowest
#: kinetic energy at the crossing, kJ; V), steps (docs/risk-design.md, "Vulnerability from
#: energy"): below 30 kJ, the low intensity class of rockfall of the Swiss hazard
#: recommendations (BRP/BWW/BUWAL 1997; Raetzo et al. 2002, Bull. Eng. Geol. Env. 61),
#: V = 0.5, the value recommended for a person in the open struck by a rockfall (range
#: 0.1-0.7; Finlay et al. 1999, AGS 2000); from 30 kJ (medium and high intensity) V = 1.
ENERGY_VULNERABILITY_KJ = ((0.0, 0.5), (30.0, 1.0))

ValueT = TypeVar("ValueT")

Counts = dict[int, int]
WidthSums = dict[int, float]


def int_keys(mapping: Mapping[int, ValueT] | Mapping[str, ValueT]) -> dict[int, ValueT]:
    """Return a copy of ``mapping`` with its keys converted to ``int`` and sorted.

    Parameters
    ----------
    mapping : mapping of int or str to values
        For example ``{"0": 12, "1": 3}`` as read back from a JSON column.

    Returns
    -------
    dict of int to values
        Keys in increasing order.

    Raises
    ------
    ValueError
        If a key is not an integer (``"1.5"``, ``"a"``) or two keys name the same integer
        (``1`` and ``"1"``).
    """
    converted: dict[int, ValueT] = {}
    for key, value in mapping.items():
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            number = int(key)
        elif isinstance(key, str) and _INTEGER.fullmatch(key):
            number = int(key)
        else:
            raise ValueError(f"key {key!r} is not an integer number of fragments")
        if number in converted:
            raise ValueError(f"key {key!r} appears twice (as int and as str)")
        converted[number] = value
    return dict(sorted(converted.items()))


def affected_width(chainages: ArrayLike, radii: ArrayLike) -> float:
    """Length of the union of the intervals ``[c - r, c + r]`` along a line.

    Parameters
    ----------
    chainages : array_like of shape (n,), m
        Where each fragment crosses the line, measured along it from its first vertex.
    radii : array_like of shape (n,), m
        The fragments' equivalent-sphere radii, >= 0.

    Returns
    -------
    float
        The affected width W, m. ``0.0`` for no fragments; ``2 r`` for one fragment. Intervals
        are not clipped to the ends of the line.

    Raises
    ------
    ValueError
        On shapes that differ, non-finite values or a negative radius.
    """
    centre = np.asarray(chainages, dtype=np.float64).ravel()
    radius = np.asarray(radii, dtype=np.float64).ravel()
    if centre.shape != radius.shape:
        raise ValueError(f"chainages and radii differ in length ({centre.size} and {radius.size})")
    if centre.size == 0:
        return 0.0
    if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(radius))):
        raise ValueError("chainages and radii must be finite (m)")
    if np.any(radius < 0.0):
        raise ValueError(f"radius must be >= 0 m, got {radius.min()} m")
    start = centre - radius
    order = np.argsort(start, kind="stable")
    start = start[order]
    end = (centre + radius)[order]
    # Sweep: an interval opens a new merged run when it starts after the furthest end so far.
    reach_so_far = np.maximum.accumulate(end)
    opens = np.ones(start.size, dtype=bool)
    opens[1:] = start[1:] > reach_so_far[:-1]
    run_start = start[opens]
    run_last = np.flatnonzero(opens)[1:] - 1
    run_end = np.append(reach_so_far[run_last], reach_so_far[-1])
    return float(np.sum(run_end - run_start))


def strip_half_widths(
    radii: ArrayLike, sines: ArrayLike, person_width_m: float
) -> NDArray[np.float64]:
    """Half-length (m) of trail on which a walker is struck by each crossing fragment.

    A walker of width ``l_p`` walking along the trail is struck when his body, centred at s,
    overlaps the stretch ``[c - r / sin theta, c + r / sin theta]`` the block sweeps: when
    ``|s - c| <= (r + l_p / 2) / sin theta`` (the walker's width too is measured across the
    block's path, along the trail it spans ``l_p / sin theta``).

    Parameters
    ----------
    radii : array_like of shape (n,), m
        Equivalent-sphere radii, >= 0.
    sines : array_like of shape (n,)
        ``|sin theta|`` of each crossing (:func:`crossing_sine`), floored here at
        ``sin MIN_CROSSING_ANGLE_DEG``; pass ones for square crossings.
    person_width_m : float
        ``l_p``, m, >= 0.

    Returns
    -------
    ndarray of shape (n,), float64, m
        ``(r + l_p / 2) / max(|sin theta|, sin theta_min)``: the exposed strip of one
        fragment alone is twice this (``(2r + l_p) / sin theta``); of several, the union of
        their intervals (:func:`affected_width` with these half-widths).
    """
    radius = np.asarray(radii, dtype=np.float64)
    sine = np.asarray(sines, dtype=np.float64)
    person = _checked_person_width(person_width_m)
    floor = np.sin(np.radians(MIN_CROSSING_ANGLE_DEG))
    return (radius + 0.5 * person) / np.maximum(np.abs(sine), floor)


def _checked_person_width(person_width_m: float) -> float:
    person = float(person_width_m)
    if not (np.isfinite(person) and person >= 0.0):
        raise ValueError(f"person width l_p must be a finite number >= 0 m, got {person_width_m!r}")
    return person


def energy_vulnerability(energy_j: ArrayLike) -> NDArray[np.float64]:
    """V of a person struck by a fragment of kinetic energy ``energy_j`` (J), from the steps of
    ``ENERGY_VULNERABILITY_KJ`` (kJ); same shape as ``energy_j``, in 0..1."""
    energy_kj = np.asarray(energy_j, dtype=np.float64) * 1e-3
    if not np.all(np.isfinite(energy_kj)) or np.any(energy_kj < 0):
        raise ValueError("crossing energies must be finite and >= 0 J")
    lows = np.array([low for low, _ in ENERGY_VULNERABILITY_KJ])
    values = np.array([v for _, v in ENERGY_VULNERABILITY_KJ])
    return values[np.clip(np.searchsorted(lows, energy_kj, side="right") - 1, 0, None)]


def lethal_width(chainages: ArrayLike, half_widths: ArrayLike, vulnerabilities: ArrayLike) -> float:
    """The lethal length of one release: ``integral over the struck length of 1 - prod_k (1 -
    V_k)``, k the fragments whose interval ``[c - h, c + h]`` covers the point (m).

    A walker at a point struck by several fragments dies unless every one of them spares him
    (independent): where intervals overlap the lethality is ``1 - prod (1 - V_k)``, not a mean.
    With every V = 1 it is :func:`affected_width`; with one fragment, ``2 h V``.

    Parameters
    ----------
    chainages, half_widths : array_like of shape (n,), m
    vulnerabilities : array_like of shape (n,), 0..1

    Returns
    -------
    float
        m, between 0 and the affected width.

    A sweep over the sorted interval ends, O(n log n) in time and O(n) in memory: the
    elementary piece between consecutive ends ``e_i < e_(i+1)`` is covered by the intervals
    that start at or before ``e_i`` and end after it, so its ``sum log(1 - V_k)`` (and its
    count of V = 1 and of covering intervals) is a difference of two prefix sums. (A fragmental
    release of a 500 m3 block crosses a section with tens of thousands of fragments: the
    pairwise cover matrix this replaced asked for 35 GiB.)
    """
    centre = np.asarray(chainages, dtype=np.float64).ravel()
    half = np.asarray(half_widths, dtype=np.float64).ravel()
    v = np.asarray(vulnerabilities, dtype=np.float64).ravel()
    if not (centre.shape == half.shape == v.shape):
        raise ValueError("chainages, half widths and vulnerabilities differ in length")
    if centre.size == 0:
        return 0.0
    if np.any((v < 0) | (v > 1)) or np.any(half < 0):
        raise ValueError("vulnerabilities must lie in 0..1 and half widths be >= 0 m")
    start, end = centre - half, centre + half
    edges = np.unique(np.concatenate([start, end]))
    left = edges[:-1]  # each elementary piece [left, left + its length]
    certain = v >= 1.0  # log(1 - 1) = -inf: counted apart
    with np.errstate(divide="ignore"):
        log_spared = np.where(certain, 0.0, np.log1p(-v))
    # sorted once: per piece, the intervals started at or before its left end, and ended
    by_start, by_end = np.argsort(start, kind="stable"), np.argsort(end, kind="stable")
    started = np.searchsorted(start[by_start], left, side="right")
    ended = np.searchsorted(end[by_end], left, side="right")

    def covering(weights: np.ndarray) -> np.ndarray:
        """Per piece: the sum of ``weights`` of the intervals covering it."""
        opened = np.concatenate([[0.0], np.cumsum(weights[by_start])])
        closed = np.concatenate([[0.0], np.cumsum(weights[by_end])])
        return opened[started] - closed[ended]

    count = covering(np.ones_like(v))
    sure = covering(certain.astype(np.float64))
    spared = np.minimum(covering(log_spared), 0.0)
    killed = np.where(count > 0.5, np.where(sure > 0.5, 1.0, -np.expm1(spared)), 0.0)
    return float(np.sum(killed * np.diff(edges)))


def _check_crossings(crossings: np.ndarray) -> None:
    names = crossings.dtype.names or ()
    missing = [name for name in REQUIRED_CROSSING_FIELDS if name not in names]
    if missing:
        raise ValueError(
            f"crossings lack the field(s) {', '.join(missing)}; expected a structured array "
            f"with at least {', '.join(REQUIRED_CROSSING_FIELDS)} (see docs/simulator-api.md)"
        )


def _check_range(release_start: int, n_releases: int) -> None:
    if int(release_start) != release_start or release_start < 0:
        raise ValueError(f"release_start must be an integer >= 0, got {release_start!r}")
    if int(n_releases) != n_releases or n_releases < 1:
        raise ValueError(f"n_releases must be an integer >= 1, got {n_releases!r}")


def harmful(
    crossings: np.ndarray,
    harm_volume_m3: float = 0.0,
    harm_energy_j: float = 0.0,
    hit_height_m: float | None = None,
) -> np.ndarray:
    """The crossings of fragments that can harm: volume >= ``harm_volume_m3`` (m3), energy
    at the crossing >= ``harm_energy_j`` (J) and, unless ``hit_height_m`` is None (the thesis:
    no filter), a passing height ``height <= hit_height_m`` (m above the ground of the block's
    lowest point). With 0, 0, None, every crossing."""
    _check_crossings(crossings)
    if hit_height_m is not None and not (np.isfinite(hit_height_m) and hit_height_m > 0):
        raise ValueError(f"hit height must be > 0 m or None, got {hit_height_m!r}")
    if not (np.isfinite(harm_volume_m3) and harm_volume_m3 >= 0):
        raise ValueError(f"harm volume must be >= 0 m3, got {harm_volume_m3!r}")
    if not (np.isfinite(harm_energy_j) and harm_energy_j >= 0):
        raise ValueError(f"harm energy must be >= 0 J, got {harm_energy_j!r}")
    keep = np.ones(crossings.size, dtype=bool)
    if harm_volume_m3 > 0:
        keep &= crossings["volume"] >= harm_volume_m3
    if harm_energy_j > 0:
        keep &= crossings["energy"] >= harm_energy_j
    if hit_height_m is not None:
        keep &= crossings["height"] <= hit_height_m
    return crossings[keep]


def crossing_sine(crossings: np.ndarray, line_coords: ArrayLike) -> NDArray[np.float64]:
    """|sin theta| of each crossing: theta between the horizontal velocity and the line.

    Parameters
    ----------
    crossings : numpy structured array
        Fields ``chainage`` (m), ``vx`` and ``vy`` (m/s).
    line_coords : array_like of shape (m, 2), m
        The control line's vertices, as given to the simulator (chainage 0 at the first).

    Returns
    -------
    ndarray of shape (n,), float64
        In 0..1; 1 (a square crossing) where the horizontal velocity is 0.
    """
    names = crossings.dtype.names or ()
    missing = [name for name in ("chainage", "vx", "vy") if name not in names]
    if missing:
        raise ValueError(f"the crossing angle needs the field(s) {', '.join(missing)}")
    coords = np.asarray(line_coords, dtype=np.float64)
    if coords.ndim != 2 or coords.shape[0] < 2 or coords.shape[1] < 2:
        raise ValueError("line_coords must hold at least two (x, y) vertices (m)")
    coords = coords[:, :2]
    steps = np.diff(coords, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    segment = np.clip(
        np.searchsorted(starts, crossings["chainage"], side="right") - 1, 0, len(steps) - 1
    )
    tangent = steps[segment] / np.where(lengths[segment] > 0, lengths[segment], 1.0)[:, None]
    vx = crossings["vx"].astype(np.float64)
    vy = crossings["vy"].astype(np.float64)
    speed = np.hypot(vx, vy)
    cross = np.abs(tangent[:, 0] * vy - tangent[:, 1] * vx)
    return np.where(speed > 0, np.minimum(1.0, cross / np.where(speed > 0, speed, 1.0)), 1.0)


def release_reach(
    crossings: np.ndarray,
    line: int,
    release_start: int,
    n_releases: int,
    *,
    width_law: str = "thesis",
    line_coords: ArrayLike | None = None,
    person_width_m: float = 0.0,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Per release: how many distinct fragments cross one line, and their affected width.

    Parameters
    ----------
    crossings : numpy structured array
        ``SimulationResult.crossings``; fields ``line``, ``release``, ``fragment``, ``radius``
        (m), ``chainage`` (m) and optionally ``time`` (s).
    line : int
        Index of the section's control line.
    release_start, n_releases : int
        The releases to count, ``release_start <= release < release_start + n_releases``;
        crossings of other releases or other lines are ignored (so a merged result can be
        summarised chunk by chunk).
    width_law : {"thesis", "oblique"}
        "thesis": each first crossing covers ``2 r`` and ``W`` is their union (the strip of
        Eq. 4.23 is then ``W + l_p``, ``person_width_m`` unused). "oblique" (needs
        ``line_coords`` and the fields ``vx``, ``vy``): each covers ``2 (r + l_p / 2) /
        max(|sin theta|, sin theta_min)`` (:func:`strip_half_widths`), the strip ``S`` is
        their union and ``W = S - l_p``.
    line_coords : array_like of shape (m, 2), m, optional
        The line's vertices (for "oblique").
    person_width_m : float
        ``l_p`` of the section, m, >= 0 (for "oblique"; 0 gives the blocks' swept width
        alone, ``2 r / sin theta`` for one block).

    Returns
    -------
    n_fragments : ndarray of shape (n_releases,), int64
        Number of distinct fragments of each release that cross the line (the sum of their
        ``weight`` when the crossings carry one, rounded to the nearest integer).
    width : ndarray of shape (n_releases,), float64, m
        Affected width W of each release as Eq. 4.23 reads it, ``W + l_p`` = the exposed
        strip (0 where no fragment crosses).
    """
    _check_crossings(crossings)
    _check_range(release_start, n_releases)
    _check_law(width_law, line_coords)
    n_fragments, width, _, _ = _release_reach(
        crossings, line, release_start, n_releases, width_law, line_coords, person_width_m
    )
    return n_fragments, width


def _check_law(width_law: str, line_coords: ArrayLike | None) -> None:
    if width_law not in WIDTH_LAWS:
        raise ValueError(f"width_law must be one of {', '.join(WIDTH_LAWS)}, got {width_law!r}")
    if width_law == "oblique" and line_coords is None:
        raise ValueError("the oblique width law needs the line's coordinates (line_coords)")


def _release_reach(
    crossings: np.ndarray,
    line: int,
    release_start: int,
    n_releases: int,
    width_law: str,
    line_coords: ArrayLike | None,
    person_width_m: float,
    *,
    lethal: bool = False,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(fragments, W, the strip, the strip's lethal length) per release; the strip is ``S``
    ("oblique") or ``W`` ("thesis", whose ``+ l_p`` the QRA adds); lethal lengths only when
    ``lethal`` (zeros otherwise)."""
    release_start, n_releases = int(release_start), int(n_releases)
    person = _checked_person_width(person_width_m)
    release = crossings["release"].astype(np.int64, copy=False)
    mine = (
        (crossings["line"] == line)
        & (release >= release_start)
        & (release < release_start + n_releases)
    )
    rows = crossings[mine]
    n_fragments = np.zeros(n_releases, dtype=np.int64)
    width = np.zeros(n_releases, dtype=np.float64)
    strip = np.zeros(n_releases, dtype=np.float64)
    strip_lethal = np.zeros(n_releases, dtype=np.float64)
    if rows.size == 0:
        return n_fragments, width, strip, strip_lethal

    # First crossing of each (release, fragment) by time; row order breaks ties.
    time = rows["time"] if "time" in (rows.dtype.names or ()) else np.zeros(rows.size)
    order = np.lexsort((np.arange(rows.size), time, rows["fragment"], rows["release"]))
    rows = rows[order]
    first = np.ones(rows.size, dtype=bool)
    first[1:] = (rows["release"][1:] != rows["release"][:-1]) | (
        rows["fragment"][1:] != rows["fragment"][:-1]
    )
    rows = rows[first]

    index = rows["release"].astype(np.int64) - release_start
    if "weight" in (rows.dtype.names or ()):
        weighted = np.bincount(index, weights=rows["weight"], minlength=n_releases)
        n_fragments += np.floor(weighted + 0.5).astype(np.int64)
    else:
        n_fragments += np.bincount(index, minlength=n_releases)
    half_width = rows["radius"].astype(np.float64)
    if width_law == "oblique":
        # the walker's width widens every fragment's interval (ADR 0004): S, then W = S - l_p
        half_width = strip_half_widths(half_width, crossing_sine(rows, line_coords), person)
    else:
        person = 0.0  # "thesis": W is the strip; the QRA adds one l_p per event
    # rows are sorted by release: one slice per release that reached the line
    bounds = np.flatnonzero(np.diff(index)) + 1
    v = energy_vulnerability(rows["energy"]) if lethal else None
    for group in np.split(np.arange(rows.size), bounds):
        at = index[group[0]]
        strip[at] = affected_width(rows["chainage"][group], half_width[group])
        width[at] = max(0.0, strip[at] - person)
        if v is not None:
            strip_lethal[at] = lethal_width(rows["chainage"][group], half_width[group], v[group])
    return n_fragments, width, strip, strip_lethal


def section_reach_counts(
    crossings: np.ndarray,
    line: int,
    release_start: int,
    n_releases: int,
    *,
    width_law: str = "thesis",
    line_coords: ArrayLike | None = None,
    person_width_m: float = 0.0,
    release_weights: ArrayLike | None = None,
) -> tuple[Counts, WidthSums]:
    """Chunk summary for one section: releases per number of fragments, and their widths.

    Parameters
    ----------
    crossings : numpy structured array
        ``SimulationResult.crossings`` (see :func:`release_reach`).
    line : int
        Index of the section's control line.
    release_start, n_releases : int
        The chunk's releases.
    width_law, line_coords, person_width_m
        As in :func:`release_reach`.
    release_weights : array_like of shape (n_releases,), optional
        The weight of each release in a stratified batch (``simulator.release_weights``,
        ADR 0017): the counts and width sums are then weighted sums (floats) that sum to the
        batch's weight; None: every release counts 1 (integers, as always before).

    Returns
    -------
    counts : dict of int to int (float when weighted)
        ``{f: number of releases with exactly f distinct fragments crossing}``; ``f = 0`` is
        always present; the counts sum to ``n_releases``.
    width_sums : dict of int to float, m
        ``{f: sum of W over those releases}``, same keys (``width_sums[0] == 0.0``); the
        strips sum to ``width_sums[f] + l_p counts[f]``.

    Notes
    -----
    Both are sums over releases: add them over chunks with :func:`combine_counts`.
    """
    n_fragments, width = release_reach(
        crossings,
        line,
        release_start,
        n_releases,
        width_law=width_law,
        line_coords=line_coords,
        person_width_m=person_width_m,
    )
    weights = _release_weights(release_weights, n_releases)
    values, inverse = np.unique(n_fragments, return_inverse=True)
    if weights is None:
        how_many = np.bincount(inverse, minlength=values.size)
        width_total = np.bincount(inverse, weights=width, minlength=values.size)
    else:
        how_many = np.bincount(inverse, weights=weights, minlength=values.size)
        width_total = np.bincount(inverse, weights=width * weights, minlength=values.size)
    counts: Counts = {0: 0 if weights is None else 0.0}
    width_sums: WidthSums = {0: 0.0}
    for f, count, total in zip(
        values.tolist(), how_many.tolist(), width_total.tolist(), strict=True
    ):
        counts[int(f)] = int(count) if weights is None else float(count)
        width_sums[int(f)] = float(total)
    return counts, width_sums


def _release_weights(release_weights: ArrayLike | None, n_releases: int) -> np.ndarray | None:
    """The releases' weights checked (finite, > 0, one per release), or None."""
    if release_weights is None:
        return None
    weights = np.asarray(release_weights, dtype=np.float64).ravel()
    if weights.size != int(n_releases):
        raise ValueError(f"{weights.size} release weights for {n_releases} releases")
    if not (np.all(np.isfinite(weights)) and np.all(weights > 0)):
        raise ValueError("release weights must be finite and > 0 (dimensionless)")
    return weights



def combine_counts(
    parts: Iterable[
        tuple[Mapping[int, int] | Mapping[str, int], Mapping[int, float] | Mapping[str, float]]
    ],
) -> tuple[Counts, WidthSums]:
    """Add chunk summaries ``(counts, width_sums)`` (int or str keys).

    Parameters
    ----------
    parts : iterable of (counts, width_sums)
        As returned by :func:`section_reach_counts`, or read back from JSON.

    Returns
    -------
    counts : dict of int to int (float where a part's counts are weighted, ADR 0017)
    width_sums : dict of int to float, m
        Sums over the parts, keys sorted, ``0`` always present.
    """
    counts: Counts = {0: 0}
    width_sums: WidthSums = {0: 0.0}
    for part_counts, part_widths in parts:
        part_counts_int = int_keys(part_counts)
        part_widths_int = int_keys(part_widths)
        extra = set(part_widths_int) - set(part_counts_int)
        if extra:
            raise ValueError(f"width_sums has keys {sorted(extra)} that counts lacks")
        for f, count in part_counts_int.items():
            weighted = isinstance(count, float)
            if f < 0 or not count >= 0 or (not weighted and int(count) != count):
                raise ValueError(
                    f"counts must map f >= 0 to integers (or weighted sums) >= 0, got {f}: {count}"
                )
            counts[f] = counts.get(f, 0) + (float(count) if weighted else int(count))
            width_sums[f] = width_sums.get(f, 0.0) + float(part_widths_int.get(f, 0.0))
    return dict(sorted(counts.items())), dict(sorted(width_sums.items()))


def reach_distribution(
    counts: Mapping[int, int] | Mapping[str, int],
    width_sums: Mapping[int, float] | Mapping[str, float],
) -> tuple[dict[int, float], dict[int, float]]:
    """P_f(X/D) and W_f from (combined) counts and width sums.

    Parameters
    ----------
    counts : mapping of f to int
        Releases with exactly ``f`` fragments reaching, ``f = 0`` included (int or str keys).
    width_sums : mapping of f to float, m
        Sum of the affected width over those releases.

    Returns
    -------
    distribution : dict of int to float
        ``{f: P_f(X/D)}``, the fraction of releases with exactly ``f`` fragments reaching;
        sums to 1 over all keys, ``f = 0`` included.
    mean_width : dict of int to float, m
        ``{f: W_f}``, the mean affected width of those releases, for every ``f`` with a
        non-zero count (``W_0 = 0``).

    Raises
    ------
    ValueError
        If there are no releases at all.
    """
    combined_counts, combined_widths = combine_counts([(counts, width_sums)])
    total = sum(combined_counts.values())
    if total <= 0:
        raise ValueError("no releases counted: cannot form P_f(X/D)")
    distribution = {f: count / total for f, count in combined_counts.items()}
    mean_width = {
        f: combined_widths[f] / count for f, count in combined_counts.items() if count > 0
    }
    return distribution, mean_width


def reach_probability(distribution: Mapping[int, float] | Mapping[str, float]) -> float:
    """P(X:D) = sum of P_f(X/D) over f >= 1: the probability that at least one fragment reaches.

    Parameters
    ----------
    distribution : mapping of f to float
        ``{f: P_f(X/D)}`` (int or str keys); ``f = 0`` is ignored.

    Returns
    -------
    float
        Between 0 and 1.
    """
    return float(sum(p for f, p in int_keys(distribution).items() if f >= 1))


def section_lethality_sums(
    crossings: np.ndarray,
    line: int,
    release_start: int,
    n_releases: int,
    *,
    width_law: str = "thesis",
    line_coords: ArrayLike | None = None,
    person_width_m: float = 0.0,
    release_weights: ArrayLike | None = None,
) -> tuple[WidthSums, WidthSums]:
    """Chunk summary of the energy vulnerability for one section, by number of fragments.

    Parameters
    ----------
    crossings, line, release_start, n_releases, width_law, line_coords, person_width_m
        As in :func:`section_reach_counts`; the crossings need the field ``energy`` (J).
    release_weights : array_like of shape (n_releases,), optional
        As in :func:`section_reach_counts`: weighted sums.

    Returns
    -------
    lethal_width_sums : dict of int to float, m
        ``{f: sum over the releases with f fragments of V_r W_r}``: "thesis", the
        :func:`lethal_width` L of the intervals ``[c - r, c + r]`` (= V_r W_r); "oblique",
        ``V_r W_r = L_S (1 - l_p / S)`` with ``L_S`` the lethal length of the strip's
        intervals (the walker's width included, as in :func:`release_reach`).
    lethality_sums : dict of int to float
        ``{f: sum over those releases of V_r}``, the mean V of the struck length (``L / W``,
        "thesis"; ``L_S / S``, "oblique"); the V of a release of zero length, a point, is
        that of its most energetic fragment.

    Notes
    -----
    Sums over releases, same keys as :func:`section_reach_counts`: they add over chunks. The
    QRA's V_f is ``(sum V_r W_r + l_p sum V_r) / (sum W + l_p n_f)``, the (W + l_p)-weighted
    mean, which with "oblique" is ``sum L_S / sum S`` exactly (``W + l_p = S``).
    """
    _check_crossings(crossings)
    _check_range(release_start, n_releases)
    _check_law(width_law, line_coords)
    n_fragments, lethal, share = _release_lethality(
        crossings, line, release_start, n_releases, width_law, line_coords, person_width_m
    )
    weights = _release_weights(release_weights, n_releases)
    if weights is not None:
        lethal, share = lethal * weights, share * weights
    values, inverse = np.unique(n_fragments, return_inverse=True)
    lethal_total = np.bincount(inverse, weights=lethal, minlength=values.size)
    share_total = np.bincount(inverse, weights=share, minlength=values.size)
    lethal_sums: WidthSums = {0: 0.0}
    share_sums: WidthSums = {0: 0.0}
    for f, total, shares in zip(
        values.tolist(), lethal_total.tolist(), share_total.tolist(), strict=True
    ):
        lethal_sums[int(f)] = float(total)
        share_sums[int(f)] = float(shares)
    return lethal_sums, share_sums


def _release_lethality(
    crossings: np.ndarray,
    line: int,
    release_start: int,
    n_releases: int,
    width_law: str,
    line_coords: ArrayLike | None,
    person_width_m: float,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Per release (or leaf world, ``risk.analyses.world_reach``): (fragments, V_r W_r in
    m, V_r), the values :func:`section_lethality_sums` sums (unweighted)."""
    n_fragments, width, strip, strip_lethal = _release_reach(
        crossings,
        line,
        release_start,
        n_releases,
        width_law,
        line_coords,
        person_width_m,
        lethal=True,
    )
    share = np.divide(strip_lethal, strip, out=np.zeros_like(strip), where=strip > 0)
    points = (strip <= 0) & (n_fragments > 0)
    if np.any(points):
        release = crossings["release"].astype(np.int64) - int(release_start)
        mine = (crossings["line"] == line) & (release >= 0) & (release < int(n_releases))
        strongest = np.zeros(int(n_releases))
        np.maximum.at(strongest, release[mine], energy_vulnerability(crossings["energy"][mine]))
        share[points] = strongest[points]
    # V_r W_r: L itself under "thesis" (strip == width), L_S - l_p V_r under "oblique"
    return n_fragments, strip_lethal - (strip - width) * share, share
