"""The exposure laws: PLL and individual risk side by side, the Poisson cap and its thesis
switch, the oblique affected width and the passing-height filter (ADR 0004), by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from risk.analyses import reach
from risk.core import parameters
from risk.qra import exposure
from risk.qra.engine import ClassInput, class_risk, expected_fatalities, fn_curve, section_risk
from risk.qra.exposure import ExposedSection, fatal_event_probability, presence_probability
from tests.risk.qra.crossings import LINE, crossing

# f_p = 960 /day, l_p = 0.5 m, v_p = 4 km/h: 0.01 persons per metre of trail
SECTION = ExposedSection(960.0, 0.5, 4.0, name="hand")


def one_class(cap: str, **changes) -> ClassInput:
    # N = 2 /yr, P_1 = 0.3, W_1 = 1.5 m, V = 0.5: lambda = 0.01 * (1.5 + 0.5) = 0.02 persons
    values = dict(
        label="c",
        annual_frequency=2.0,
        distribution={0: 0.7, 1: 0.3},
        widths={1: 1.5},
        vulnerability=0.5,
        exposure_cap=cap,
    )
    values.update(changes)
    return ClassInput(**values)


def test_individual_risk_and_pll_by_hand():
    result = section_risk([one_class("thesis")], SECTION, trips_per_year=250.0)
    # PLL: 2 * 0.3 * 0.5 * 0.02 = 0.006 deaths/yr among all visitors (below the cap: the same
    # as the thesis's capped number)
    assert expected_fatalities([one_class("thesis")], SECTION) == pytest.approx(0.006)
    assert result.total == pytest.approx(0.006)
    # one person, 250 trips/yr: p = 250 * 2 m / (365 * 24 * 1000 * 4 m/yr) = 1.4269e-5
    p = 250 * 2.0 / (365 * 24 * 1000 * 4.0)
    assert presence_probability(250.0, 1.5, 0.5, 4.0) == pytest.approx(p, rel=1e-12)
    assert result.individual_risk == pytest.approx(2 * 0.3 * 0.5 * p, rel=1e-12)  # 4.28e-6
    # the same person as a share of the flow: IR = PLL * (trips/yr / 365) / f_p
    assert result.individual_risk == pytest.approx(0.006 * (250 / 365) / 960, rel=1e-12)
    assert result.classes[0].individual_risk == result.individual_risk
    # a person who walks it 50 times a year carries a fifth of it
    hiker = section_risk([one_class("thesis")], SECTION, trips_per_year=50.0)
    assert hiker.individual_risk == pytest.approx(result.individual_risk / 5, rel=1e-12)
    # the IR does not depend on the cap law, nor on the crowd
    busy = ExposedSection(96_000.0, 0.5, 4.0)
    for cap in exposure.EXPOSURE_CAPS:
        assert section_risk([one_class(cap)], busy).individual_risk == pytest.approx(
            result.individual_risk, rel=1e-12
        )
    assert section_risk([one_class("poisson")], SECTION).to_dict()["individual_risk"] == (
        pytest.approx(result.individual_risk)
    )


def test_the_poisson_cap_by_hand():
    # 1 - exp(-V lambda) = 1 - exp(-0.01) = 0.00995017
    result = class_risk(one_class("poisson"), SECTION)
    assert result.risk == pytest.approx(2 * 0.3 * (1 - math.exp(-0.5 * 0.02)), rel=1e-12)
    assert result.exposures[1] == pytest.approx(1 - math.exp(-0.02), rel=1e-12)
    # a crowd: lambda = 2 persons, V = 0.5: P(at least one death) = 1 - e^-1 = 0.632, where
    # the thesis's V min(1, lambda) gives 0.5 (it undercounts a busy trail when V < 1)
    crowd = ExposedSection(96_000.0, 1.5, 4.0)
    assert fatal_event_probability(96_000.0, 0.5, 1.5, 4.0, 0.5, "poisson") == pytest.approx(
        1 - math.exp(-1.0)
    )
    assert fatal_event_probability(96_000.0, 0.5, 1.5, 4.0, 0.5, "thesis") == pytest.approx(0.5)
    row = class_risk(one_class("poisson", widths={1: 0.5}), crowd)
    assert row.risk == pytest.approx(2 * 0.3 * (1 - math.exp(-1.0)))
    # below the cap the thesis's number is the expected deaths per event: an upper bound
    assert (
        class_risk(one_class("poisson"), SECTION).risk
        < class_risk(one_class("thesis"), SECTION).risk
    )
    # the Poisson total is the F-N curve's F(1); the PLL its sum
    narrow = [one_class("poisson", widths={1: 0.5})]
    _, frequency = fn_curve(narrow, crowd)
    assert frequency[0] == pytest.approx(row.risk, rel=1e-9)
    assert frequency.sum() == pytest.approx(expected_fatalities(narrow, crowd), rel=1e-9)
    # vectorised as the per-batch series use it
    out = fatal_event_probability(960.0, np.array([[1.5, 0.0]]), 0.5, 4.0, np.array([0.5, 1.0]))
    assert out.shape == (1, 2)
    assert out[0, 1] == pytest.approx(1 - math.exp(-0.005))
    with pytest.raises(ValueError, match="exposure_cap must be one of poisson, thesis"):
        fatal_event_probability(960.0, 1.0, 0.5, 4.0, 1.0, "min")


def test_the_thesis_switch_gives_the_old_numbers():
    # what class_risk computed before the switch: min(1, lambda) V, 2 persons capped at 1
    crowd = ExposedSection(192_000.0, 0.5, 4.0)
    thesis = class_risk(one_class("thesis", vulnerability=1.0), crowd)
    assert thesis.exposures == {1: 1.0}
    assert thesis.risk == pytest.approx(2 * 0.3 * 1.0)
    poisson = class_risk(one_class("poisson", vulnerability=1.0), crowd)
    assert poisson.risk == pytest.approx(2 * 0.3 * (1 - math.exp(-4.0)))
    assert ClassInput("x", 1.0, {}, {}).exposure_cap == exposure.DEFAULT_EXPOSURE_CAP == "poisson"


def test_the_site_defaults_are_documented_values():
    assert parameters.qra_settings({}) == {
        "exposure_cap": "poisson",
        "trips_per_year": 250.0,
        "vulnerability_law": "table",
    }
    assert parameters.DEFAULT_TRIPS_PER_YEAR == exposure.DEFAULT_TRIPS_PER_YEAR
    assert parameters.reach_settings({}) == {"width_law": "oblique", "hit_height_m": 2.0}
    assert parameters.reach_settings({"width_law": "thesis", "hit_height_m": None}) == {
        "width_law": "thesis",
        "hit_height_m": None,
    }


# -- the affected width of an oblique crossing, the passing height ------------------------------

def width_of(rows, law):
    _, width = reach.release_reach(rows, 0, 0, 1, width_law=law, line_coords=LINE)
    return float(width[0])


def test_an_oblique_crossing_sweeps_2r_over_sin_theta():
    square = crossing(50.0, 0.0, -8.0)  # heading south across the east-going segment
    assert width_of(square, "oblique") == pytest.approx(1.0)
    assert width_of(square, "thesis") == pytest.approx(1.0)
    at_30 = crossing(50.0, 8.0 * math.cos(math.radians(30)), -8.0 * math.sin(math.radians(30)))
    assert width_of(at_30, "oblique") == pytest.approx(2.0)  # 2r / sin 30 deg
    assert width_of(at_30, "thesis") == pytest.approx(1.0)  # the thesis: 2r whatever the angle
    # on the north-going segment (chainage > 100 m) a block heading north-east at 45 deg
    at_45 = crossing(150.0, 5.0, 5.0)
    assert width_of(at_45, "oblique") == pytest.approx(1.0 / math.sin(math.radians(45)))
    # a grazing block is held at theta_min = 10 deg: 2r / sin 10 deg = 5.76 m, not infinite
    grazing = crossing(50.0, 8.0, -0.01)
    floor = 1.0 / math.sin(math.radians(reach.MIN_CROSSING_ANGLE_DEG))
    assert width_of(grazing, "oblique") == pytest.approx(floor)
    # a block falling straight down (no horizontal velocity) covers its diameter
    assert width_of(crossing(50.0, 0.0, 0.0), "oblique") == pytest.approx(1.0)
    with pytest.raises(ValueError, match="needs the line's coordinates"):
        reach.release_reach(at_30, 0, 0, 1, width_law="oblique")
    with pytest.raises(ValueError, match="width_law must be one of"):
        reach.release_reach(at_30, 0, 0, 1, width_law="wide", line_coords=LINE)


def test_a_crossing_above_the_hit_height_is_not_counted():
    rows = np.concatenate(
        [
            crossing(20.0, 0.0, -5.0, height=5.0, release=0),  # 5 m above the trail: a miss
            crossing(40.0, 0.0, -5.0, height=1.5, release=1),  # bottom at 1.5 m: a hit
            crossing(60.0, 0.0, -5.0, height=2.0, release=2),  # at 2 m: a hit
        ]
    )
    low = reach.harmful(rows, hit_height_m=2.0)
    assert low["release"].tolist() == [1, 2]
    counts, _ = reach.section_reach_counts(low, 0, 0, 3)
    assert counts == {0: 1, 1: 2}
    # the thesis: no filter, the block 5 m up counts
    counts, _ = reach.section_reach_counts(reach.harmful(rows, hit_height_m=None), 0, 0, 3)
    assert counts == {0: 0, 1: 3}
    with pytest.raises(ValueError, match="hit height must be > 0 m"):
        reach.harmful(rows, hit_height_m=0.0)


def test_a_fragment_first_high_then_low_counts_at_its_low_crossing():
    rows = np.concatenate(
        [crossing(10.0, 0.0, -5.0, height=6.0), crossing(30.0, 0.0, -5.0, radius=0.2, height=0.1)]
    )
    rows["time"] = [1.0, 2.0]
    low = reach.harmful(rows, hit_height_m=2.0)
    _, width = reach.release_reach(low, 0, 0, 1, width_law="oblique", line_coords=LINE)
    assert width[0] == pytest.approx(0.4)


def test_the_qra_keys_are_not_simulation_inputs_and_the_reach_keys_are():
    from types import SimpleNamespace

    from risk.analyses.fingerprints import SiteInputs, scenario_fingerprint

    inputs = SiteInputs(srid=2056, dem="a", landcover=None, sources=(), sections=(), fences=())
    volume_class = SimpleNamespace(pk=1, representative_volumes=[1.0])

    def fingerprint(**params):
        return scenario_fingerprint(
            inputs=inputs,
            volume_class=volume_class,
            fragmentation=True,
            fences=False,
            parameters=params,
            n_releases=100,
            chunk_size=10,
            seed=0,
        )

    base = fingerprint()
    assert fingerprint(exposure_cap="thesis", trips_per_year=50) == base
    assert fingerprint(width_law="thesis") != base
    assert fingerprint(hit_height_m=None) != base


@pytest.mark.django_db
def test_the_site_qra_serves_pll_and_individual_risk_and_names_its_laws(site):
    from risk.qra import selectors
    from tests.risk import factories as f

    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    thesis = selectors.site_qra(site=site, fragmentation=False, fences=False, with_ci=False)
    (section,) = thesis["sections"]
    assert float(f"{section['total_risk']:.2g}") == 0.012  # table 5.4 with the thesis law
    assert thesis["exposure"]["exposure_cap"] == "thesis"
    assert thesis["exposure"]["trips_per_year"] == 250.0
    # these scenarios do not record the reach laws: computed before them, with the thesis's
    assert thesis["exposure"]["reach"] == [{"width_law": "thesis", "hit_height_m": None}]
    assert "thesis" in thesis["unit"]
    # one person, 250 of the 1400 x 365 yearly passes: IR = PLL * 250 / (1400 * 365) below the cap
    share = 250.0 / (1400.0 * 365.0)
    assert section["individual_risk"] == pytest.approx(section["expected_fatalities"] * share)
    for entry in section["classes"]:
        assert entry["individual_risk"] <= entry["risk"]
    assert thesis["individual_risk"] == pytest.approx(section["individual_risk"])

    site.parameters = {**site.parameters, "exposure_cap": "poisson", "trips_per_year": 50}
    site.save(update_fields=["parameters"])
    poisson = selectors.site_qra(site=site, fragmentation=False, fences=False, with_ci=False)
    (after,) = poisson["sections"]
    assert poisson["exposure"]["exposure_cap"] == "poisson"
    assert "at least one visitor" in poisson["unit"]
    assert after["total_risk"] < section["total_risk"]  # 1 - exp(-x) < x
    assert after["expected_fatalities"] == pytest.approx(section["expected_fatalities"])
    assert after["individual_risk"] == pytest.approx(section["individual_risk"] / 5)


# -- the energy vulnerability law -------------------------------------------------------------


def test_the_energy_law_steps_and_the_lethal_length_by_hand():
    # below 30 kJ V = 0.5, from 30 kJ V = 1 (docs/risk-design.md, "Vulnerability from energy")
    assert reach.energy_vulnerability([0.0, 135.0, 29_999.0, 30_000.0, 5e6]).tolist() == [
        0.5,
        0.5,
        0.5,
        1.0,
        1.0,
    ]
    # two 1 m fronts [0, 1] and [0.5, 1.5], V = 0.5 each: [0, 0.5] one covers (0.5), [0.5, 1]
    # both (1 - 0.5 * 0.5 = 0.75), [1, 1.5] one (0.5): 0.25 + 0.375 + 0.25 m
    assert reach.lethal_width([0.5, 1.0], [0.5, 0.5], [0.5, 0.5]) == pytest.approx(0.875)
    assert reach.lethal_width([0.0, 3.0], [1.0, 1.0], [1.0, 1.0]) == pytest.approx(
        reach.affected_width([0.0, 3.0], [1.0, 1.0])
    )
    assert reach.lethal_width([], [], []) == 0.0


def _lethal_width_pairwise(centre, half, v):
    """The lethal length written out point by point (the definition, O(n^2)): at the middle
    of every elementary piece, 1 - prod (1 - V_k) over the intervals covering it."""
    edges = np.unique(np.concatenate([centre - half, centre + half]))
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        middle = 0.5 * (a + b)
        covering = (centre - half <= middle) & (middle <= centre + half)
        if covering.any():
            total += (1.0 - float(np.prod(1.0 - v[covering]))) * (b - a)
    return total


def test_the_lethal_length_is_its_definition_on_random_fronts():
    # the sweep against the definition: touching, nested, zero-width and V = 0 / 1 fronts
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(1, 40))
        centre = np.round(rng.uniform(0.0, 30.0, n), int(rng.integers(0, 3)))
        half = np.round(rng.uniform(0.0, 4.0, n), int(rng.integers(0, 3)))
        half[rng.random(n) < 0.1] = 0.0
        v = rng.choice([0.0, 0.05, 0.3, 0.5, 0.9, 1.0], n)
        want = _lethal_width_pairwise(centre, half, v)
        got = reach.lethal_width(centre, half, v)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert got <= reach.affected_width(centre, half) * (1 + 1e-12)


def test_the_lethal_length_of_tens_of_thousands_of_fragments_fits_in_memory():
    # a fragmental release of a 500 m3 block crossed one avaGar section with 48,266
    # fragments: the pairwise cover matrix asked for 35 GiB and killed the worker. The sweep
    # is O(n) in memory; with V = 1 everywhere it is the union (affected_width)
    rng = np.random.default_rng(3)
    n = 60_000
    centre, half = rng.uniform(0.0, 400.0, n), rng.uniform(0.05, 1.0, n)
    assert reach.lethal_width(centre, half, np.ones(n)) == pytest.approx(
        reach.affected_width(centre, half), rel=1e-12
    )
    v = rng.uniform(0.0, 1.0, n)
    assert 0.0 < reach.lethal_width(centre, half, v) <= reach.affected_width(centre, half)


def energy_rows():
    # release 0: one fragment of r = 0.5 m at 10 kJ (V 0.5); release 1: a fragment at 50 kJ
    # (V 1) at chainage 20 m and one at 1 kJ (V 0.5) at 30 m, both square to the line
    rows = np.concatenate(
        [
            crossing(50.0, 0.0, -5.0, release=0),
            crossing(20.0, 0.0, -5.0, release=1, fragment=0),
            crossing(30.0, 0.0, -5.0, release=1, fragment=1),
        ]
    )
    rows["energy"] = [10e3, 50e3, 1e3]
    return rows


def test_the_energy_sums_and_the_v_of_each_f_by_hand():
    from risk.qra.engine import energy_vulnerability_by_fragments

    law = {"width_law": "oblique", "line_coords": LINE}
    lethal, shares = reach.section_lethality_sums(energy_rows(), 0, 0, 2, **law)
    assert lethal == pytest.approx({0: 0.0, 1: 0.5, 2: 1.5})  # L = 2r V summed
    assert shares == pytest.approx({0: 0.0, 1: 0.5, 2: 0.75})  # L / W
    counts, widths = reach.section_reach_counts(energy_rows(), 0, 0, 2, **law)
    batch = {"counts": counts, "width_sum": widths, "lethal_width_sum": lethal}
    batch["lethality_sum"] = shares
    # V_f = (L + l_p V_r) / (W + l_p): f = 1, (0.5 + 0.25) / 1.5; f = 2, (1.5 + 0.375) / 2.5
    assert energy_vulnerability_by_fragments([batch], 0.5) == pytest.approx({1: 0.5, 2: 0.75})
    # batches stored before the energy sums: None (the QRA then takes V = 1)
    assert energy_vulnerability_by_fragments([{"counts": counts, "width_sum": widths}], 0.5) is None


@pytest.mark.django_db
def test_the_site_chooses_the_energy_law(site):
    from risk.analyses.models import SectionReach
    from risk.qra import selectors
    from tests.risk import factories as f

    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    table = selectors.site_qra(site=site, fragmentation=False, fences=False, with_ci=False)
    site.parameters = {**site.parameters, "vulnerability_law": "energy"}
    site.save(update_fields=["parameters"])
    # these reaches predate the energy sums: every class at V = 1, the safe side
    energy = selectors.site_qra(site=site, fragmentation=False, fences=False, with_ci=False)
    assert energy["exposure"]["vulnerability_law"] == "energy"
    classes = energy["sections"][0]["classes"]
    assert [c["vulnerability"] for c in classes] == [1.0] * len(classes)
    assert energy["sections"][0]["total_risk"] > table["sections"][0]["total_risk"]
    # with the sums, the class's V is the energy law's: every release 1 fragment at V 0.5
    smallest = SectionReach.objects.filter(
        scenario__analysis=site.analyses.latest_done(),
        scenario__fragmentation=False,
        scenario__fences=False,
        scenario__volume_class__order=0,
    ).get()
    for batch in smallest.chunk_reach:
        widths = batch["width_sum"]
        batch["lethal_width_sum"] = {k: 0.5 * w for k, w in widths.items()}
        batch["lethality_sum"] = {
            k: 0.5 * n if k != "0" else 0.0 for k, n in batch["counts"].items()
        }
    smallest.save(update_fields=["chunk_reach"])
    energy = selectors.site_qra(site=site, fragmentation=False, fences=False, with_ci=False)
    assert energy["sections"][0]["classes"][0]["vulnerability"] == pytest.approx(0.5)
