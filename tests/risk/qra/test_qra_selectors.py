"""Selectors: the QRA from SectionReach rows, the active MF table and V (table 5.4)."""

from __future__ import annotations

import pytest

from risk.analyses import selectors as analysis_selectors
from risk.analyses import services as analysis_services
from risk.analyses.models import Scenario
from risk.core.status import Status
from risk.pipeline import planning
from risk.qra import assessment, selectors, uncertainty
from risk.sites import services
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


@pytest.mark.parametrize(
    ("fragmentation", "fences", "total"),
    [(False, False, 0.012), (True, False, 3.5e-4), (False, True, 2.5e-3), (True, True, 2.3e-4)],
)
def test_site_risk_reproduces_table_5_4_from_stored_results(site, fragmentation, fences, total):
    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    qra = selectors.site_qra(site=site, fragmentation=fragmentation, fences=fences)
    assert qra["configuration"] == {"fragmentation": fragmentation, "fences": fences}
    (section,) = qra["sections"]
    assert float(f"{section['total_risk']:.2g}") == total
    assert qra["total_risk"] == pytest.approx(section["total_risk"])
    rows = f.THESIS_REACH[(fragmentation, fences)]
    for entry, (p_reach, exposure), thesis in zip(
        section["classes"], rows, f.THESIS_CLASSES, strict=True
    ):
        assert entry["label"] == thesis[0]
        assert entry["annual_frequency"] == thesis[4]
        assert entry["reach_probability"] == pytest.approx(p_reach)
        assert entry["exposure"] == pytest.approx(exposure, abs=1e-9)
        assert entry["risk"] == pytest.approx(thesis[4] * thesis[5] * p_reach * exposure)
        if entry["risk"] > 0:
            assert entry["ci_low"] <= entry["risk"] <= entry["ci_high"]
    assert section["ci_low"] <= section["total_risk"] <= section["ci_high"]


def test_risk_uses_the_active_table_and_the_latest_done_analysis(site):
    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    before = selectors.site_qra(site=site, fragmentation=False, fences=False)["total_risk"]
    doubled = {c[0]: 2 * c[4] for c in f.THESIS_CLASSES}
    services.mf_table_create(site=site, frequencies=doubled, activate=True)
    after = selectors.site_qra(site=site, fragmentation=False, fences=False)
    assert after["total_risk"] == pytest.approx(2 * before)
    assert after["mf_table"]["version"] == 2
    # a newer analysis that has not finished does not replace the results
    site.analyses.create(status=Status.RUNNING)
    assert selectors.site_qra(site=site, fragmentation=False, fences=False)["total_risk"] == (
        pytest.approx(2 * before)
    )


def test_risk_without_results_or_table_is_zero_not_an_error(site):
    f.TrailSectionFactory(site=site)
    qra = selectors.site_qra(site=site, fragmentation=True, fences=False)
    assert qra["analysis_id"] is None and qra["mf_table"] is None
    assert qra["sections"][0]["total_risk"] == 0.0


def test_section_risk_has_four_configurations_reductions_and_fn_curve(site):
    (section,) = f.thesis_site(site)
    f.done_analysis(site, [section])
    result = selectors.section_qra(section=section)
    configurations = {
        (c["configuration"]["fragmentation"], c["configuration"]["fences"]): c
        for c in result["configurations"]
    }
    assert set(configurations) == set(f.THESIS_REACH)
    natural = configurations[(False, False)]["total_risk"]
    fenced = configurations[(False, True)]["total_risk"]
    reduction = result["fence_reduction"]["unfragmented"]
    assert reduction["absolute"] == pytest.approx(natural - fenced)
    assert reduction["relative"] == pytest.approx(0.8, abs=0.03)  # thesis: "80 %"
    curve = configurations[(True, False)]["fn_curve"]
    assert curve[0]["fatalities"] == 1
    frequencies = [p["annual_frequency"] for p in curve]
    assert frequencies == sorted(frequencies, reverse=True)


def test_vulnerability_per_number_of_fragments(site):
    (section,) = f.thesis_site(site)
    f.done_analysis(site, [section])
    big = site.volume_classes.get(label=">500")
    base = selectors.site_qra(site=site, fragmentation=True, fences=False)
    services.vulnerability_set(volume_class=big, value=1.0, fragments_max=1)
    services.vulnerability_set(volume_class=big, value=0.25, fragments_min=2)  # f = 2 reaches
    lowered = selectors.site_qra(site=site, fragmentation=True, fences=False)
    old = base["sections"][0]["classes"][-1]
    new = lowered["sections"][0]["classes"][-1]
    assert new["vulnerability"] == 0.25
    assert new["risk"] == pytest.approx(old["risk"] / 4)


def test_site_list_and_progress(site):
    f.SourceAreaFactory(site=site)
    services.volume_classes_replace(
        site=site,
        classes=[{"label": "a", "lower_m3": 0, "upper_m3": None, "representative_volumes": [1]}],
    )
    analysis = analysis_services.analysis_request(site=site)
    for scenario in analysis.scenarios.all():
        planning.round_chunks_create(scenario)  # as the pipeline does: round 0
    chunk = analysis.scenarios.first().chunks.first()
    chunk.status = Status.DONE
    chunk.save()
    Scenario.objects.filter(pk=chunk.scenario_id).update(releases_done=chunk.n_releases)
    (listed,) = analysis_selectors.site_list()
    progress = analysis_selectors.progress_of(listed.last_analysis)
    assert progress["chunks_total"] == 4 * 3 and progress["chunks_done"] == 1
    assert progress["releases_total"] == 4 * 30 and progress["releases_done"] == 10
    assert progress["fraction"] == pytest.approx(10 / 120)


def _distribution(counts: dict, width_sum: dict) -> tuple[dict[int, float], dict[int, float], int]:
    """The reference: {f: P_f} and {f: W_f (m)} of one chunk from its counts and width sums."""
    counts_int = {int(f): int(c) for f, c in counts.items()}
    n = sum(counts_int.values())
    if n == 0:
        return {}, {}, 0
    widths = {int(f): float(w) for f, w in width_sum.items()}
    distribution = {f: c / n for f, c in counts_int.items()}
    mean_width = {f: widths.get(f, 0.0) / c for f, c in counts_int.items() if c > 0}
    return distribution, mean_width, n


def test_vectorised_chunk_risks_equal_the_engine_class_risk_chunk_by_chunk(site):
    from risk.models import SectionReach
    from risk.qra import engine as qra

    (section,) = f.thesis_site(site)
    f.done_analysis(site, [section])
    section.visitors_per_day = 60_000.0  # busy: the exposure cap bites for wide fronts
    vulnerability = assessment.vulnerability_function([])
    for reach in SectionReach.objects.filter(section=section).select_related("scenario"):
        class_input = qra.ClassInput(
            label="x", annual_frequency=0.3, distribution={}, widths={}, vulnerability=vulnerability
        )
        n, risks = assessment.chunk_class_risks(reach, class_input, section)
        for k, entry in enumerate(reach.chunk_reach):
            distribution, widths, releases = _distribution(entry["counts"], entry["width_sum"])
            expected = qra.class_risk(
                qra.ClassInput(
                    label="x",
                    annual_frequency=0.3,
                    distribution=distribution,
                    widths=widths,
                    vulnerability=vulnerability,
                ),
                section,
            ).risk
            assert n[k] == releases
            assert risks[k] == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_batched_bootstrap_equals_the_engine_bootstrap_per_series():
    import numpy as np

    rng = np.random.default_rng(7)
    values = rng.gamma(2.0, 1e-4, size=(9, 5))
    weights = rng.integers(50, 100, size=(9, 5)).astype(float)
    low, high = uncertainty.bootstrap_many(values, weights, n_boot=500, seed=3, level=0.9)
    for j in range(5):
        interval = uncertainty.bootstrap_ci(
            values[:, j], weights=weights[:, j], n_boot=500, seed=3, level=0.9
        )
        assert low[j] == pytest.approx(interval.low, rel=1e-12)
        assert high[j] == pytest.approx(interval.high, rel=1e-12)


def test_every_section_and_the_site_are_read_against_the_lines(site):
    # the QRA's own entries (site and section views): the zone is the one of their
    # individual-risk interval, against the site's lines
    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    site.parameters = {**(site.parameters or {}), "stop_rule": {"lower_line": 1e-7}}
    site.save(update_fields=["parameters"])
    seen = set()
    for fragmentation, fences in f.THESIS_REACH:
        qra = selectors.site_qra(site=site, fragmentation=fragmentation, fences=fences)
        for entry in [*qra["sections"], qra]:
            read = entry["acceptability"]
            assert read["lower_line"] == 1e-7 and read["upper_line"] == 1e-4
            low, high = read["interval"]
            # the interval read is the entry's own
            assert high == entry["individual_risk_ci_high"]
            assert low == entry["individual_risk_ci_low"] <= entry["individual_risk"]
            # and the zone follows from it, written out here
            if high < 1e-8:
                expected = "negligible"
            elif high < 1e-7:
                expected = "below"
            elif low > 1e-4:
                expected = "above"
            elif low > 1e-7 and high < 1e-4:
                expected = "between"
            else:
                expected = "straddles"
            assert read["zone"] == expected, (read, entry["name"] if "name" in entry else "site")
            assert read["unresolved_parts"] == entry["unresolved_parts"]
            seen.add(read["zone"])
        (section,) = sections
        view = selectors.section_qra(section=section, fragmentation=fragmentation, fences=fences)
        (configuration,) = view["configurations"]
        assert configuration["acceptability"] == qra["sections"][0]["acceptability"]
    assert seen - {"straddles", "unknown"}, seen  # the thesis site is decided somewhere


def test_the_site_total_is_read_off_its_own_interval_not_off_its_sections(site):
    # two like sections, each clear below a line while their sum (one person walking both)
    # is above it: the total's zone comes from the total's interval
    sections = f.thesis_site(site, n_sections=2)
    f.done_analysis(site, sections)
    qra = selectors.site_qra(site=site, fragmentation=False, fences=False)
    highs = [s["individual_risk_ci_high"] for s in qra["sections"]]
    total_low = qra["individual_risk_ci_low"]
    assert max(highs) < total_low  # the model allows a line between them
    line = 0.5 * (max(highs) + total_low)
    site.parameters = {**site.parameters, "stop_rule": {"lower_line": line, "upper_line": 1.0}}
    site.save(update_fields=["parameters"])
    qra = selectors.site_qra(site=site, fragmentation=False, fences=False)
    assert [s["acceptability"]["zone"] for s in qra["sections"]] == ["below", "below"]
    assert qra["acceptability"]["zone"] == "between"
