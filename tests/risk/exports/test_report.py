"""The report of an analysis: its HTML page and its PDF (WeasyPrint) render for an
analysed site, with their pages, tables and figures, and nothing fetched from elsewhere."""

from __future__ import annotations

import io
import re

import pytest

from tests.conftest import ARTIFACTS
from tests.frontend.conftest import CLASSES, build_analysed_site

pytestmark = pytest.mark.django_db

FIGURES = ("figure-risk-map", "figure-fn", "figure-reach", "figure-energy", "figure-deposits")


@pytest.fixture
def analysed(media_root, tmp_path):
    return build_analysed_site(tmp_path)


def test_the_html_report_has_its_sections_tables_and_figures(engineer_client, analysed):
    analysis = analysed.analysis
    response = engineer_client.get(f"/analyses/{analysis.pk}/report/")
    assert response.status_code == 200
    html = response.content.decode()
    for figure in FIGURES:
        match = re.search(rf'<figure id="{figure}"[^>]*>\s*<img src="data:image/png;base64,', html)
        assert match, figure
    assert html.count('class="numbers table-54"') == 2 * len(analysed.sections)
    for section in analysed.sections:
        assert f'data-section-id="{section.pk}"' in html
    for label, *_ in CLASSES:
        assert f'<th scope="row">{label}</th>' in html
    assert "Unfragmented rockfalls" in html and "Fragmental rockfalls" in html
    assert "F = 1e-4 / N: tolerable limit" in html  # the criterion is named
    assert "bounded (0.001 m3)" in html  # the simulator mode and harm volume of each scenario
    assert 'id="calibration-state"' in html and "Not calibrated on this site" in html
    assert f'href="/api/analyses/{analysis.pk}/report.pdf"' in html
    assert "<script" not in html and "<style" not in html  # the page's CSP holds
    # the site total and the fence reduction of the API
    qra = engineer_client.get(f"/api/sites/{analysed.site.pk}/qra/?fragmentation=1&fences=0")
    assert f"{qra.json()['total_risk']:.2e}" in html
    # the exposure laws the numbers came from, and the individual risk beside the PLL
    assert "Exposure cap (exposure_cap)</th><td>poisson: P(at least one death" in html
    assert "one person walking the section 250 times a year" in html
    assert "oblique: each crossing sweeps 2r / max(|sin theta|, sin 10 deg)" in html
    assert "passes &lt;= 2 m above the ground" in html
    assert html.count("Annual individual risk, one person") == 2 * len(analysed.sections)
    section = qra.json()["sections"][0]
    assert f"{section['individual_risk']:.2e}" in html
    assert f"{section['expected_fatalities']:.2e}" in html
    # each section's side of the acceptability lines, as the API reads it
    assert html.count("Individual risk against the lines 1e-06 and 1e-04 /yr") == 2 * len(
        analysed.sections
    )
    read = section["acceptability"]
    assert f'<td data-zone="{read["zone"]}">{read["text"]}</td>' in html


def test_the_pdf_report_has_pages_and_embedded_figures(engineer_client, analysed):
    from pypdf import PdfReader

    analysis = analysed.analysis
    response = engineer_client.get(f"/api/analyses/{analysis.pk}/report.pdf")
    assert response.status_code == 200, response.content[:500]
    assert response["Content-Type"] == "application/pdf"
    assert response["Content-Disposition"] == (
        f'attachment; filename="testhang-analysis-{analysis.pk}-report.pdf"'
    )
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "report-analysis.pdf").write_bytes(response.content)  # to look at
    reader = PdfReader(io.BytesIO(response.content))
    assert len(reader.pages) >= 4
    images = [image for page in reader.pages for image in page.images]
    assert len(images) >= len(FIGURES)
    assert all(image.image.width >= 600 for image in images[: len(FIGURES)])
    text = "\n".join(page.extract_text() for page in reader.pages)
    for needle in (
        "Testhang",
        "Risk per section",
        "Annual probability of loss of life",
        "Risk reduction bought by the fences",
        "Validation status",
        "page 1 of",
    ):
        assert needle in text, needle
    # the second request is served from the cache: the same bytes
    again = engineer_client.get(f"/api/analyses/{analysis.pk}/report.pdf")
    assert again.content == response.content


def test_a_changed_input_renders_a_new_report(engineer_client, analysed):
    from risk.sites import services

    analysis = analysed.analysis
    first = engineer_client.get(f"/analyses/{analysis.pk}/report/").content
    vc = analysed.site.volume_classes.order_by("order").first()
    services.vulnerability_set(volume_class=vc, value=0.5)
    second = engineer_client.get(f"/analyses/{analysis.pk}/report/").content
    assert first != second


def test_no_report_before_the_analysis_is_done(engineer_client, analysed):
    from risk.models import Analysis

    running = Analysis.objects.create(site=analysed.site, status="running")
    assert engineer_client.get(f"/analyses/{running.pk}/report/").status_code == 404
    response = engineer_client.get(f"/api/analyses/{running.pk}/report.pdf")
    assert response.status_code == 400 and "no report yet" in response.content.decode()


def test_weasyprint_fetches_nothing_but_data_and_static_files():
    from risk.exports.report import _url_fetcher

    fetcher = _url_fetcher()
    for url in ("https://example.org/x.css", "file:///etc/passwd", "http://127.0.0.1/"):
        with pytest.raises(ValueError):
            fetcher.fetch(url)
    found = fetcher.fetch("https://report.invalid/static/risk/report.css")
    assert b"@page" in found.read()


def _html(engineer_client, analysed) -> str:
    response = engineer_client.get(f"/analyses/{analysed.analysis.pk}/report/")
    assert response.status_code == 200
    return response.content.decode()


def test_probabilities_are_printed_in_significant_figures(engineer_client, analysed):
    from risk.templatetags.report_numbers import sig

    html = _html(engineer_client, analysed)
    assert "<td>0.000</td>" not in html
    qra = engineer_client.get(f"/api/sections/{analysed.sections[2].pk}/qra/").json()
    for entry in qra["configurations"]:
        for item in entry["classes"]:
            assert f"<td>{sig(item['reach_probability'])}</td>" in html
            assert f"<td>{sig(item['exposure'])}</td>" in html
    assert [sig(v) for v in (2.34e-4, 0.0531, 0.5333, 1.0, 0.0)] == [
        "2.3e-4",
        "0.053",
        "0.53",
        "1",
        "0",
    ]


def test_the_report_holds_what_it_takes_to_run_the_analysis_again(engineer_client, analysed):
    from django.utils.html import escape

    from risk.core.version import software_version
    from risk.models import Scenario, Site, Vulnerability
    from simulator import materials as library

    parameters = {
        "n_releases": 30,
        "chunk_size": 10,
        "seed": 12345,
        "dt": 0.002,
        "releases": {"height": 1.5, "jitter": 0.25},
        "materials": {"3": {"material": "thesis-foj", "overrides": {"a1": 0.0042}}},
    }
    Site.objects.filter(pk=analysed.site.pk).update(parameters=parameters)
    # the materials table shows what the scenarios ran with (their snapshot of the parameters)
    Scenario.objects.filter(analysis=analysed.analysis).update(parameters=parameters)
    html = _html(engineer_client, analysed)
    rows = {
        "n_releases": 30,
        "chunk_size": 10,
        "seed": 12345,
        "dt": 0.002,
        "releases.height": 1.5,
        "releases.jitter": 0.25,
        "materials.3.material": "thesis-foj",
        "materials.3.overrides.a1": 0.0042,
    }
    for key, value in rows.items():
        assert f'<tr><th scope="row">{key}</th><td>{value}</td></tr>' in html, key
    for scenario in analysed.scenarios:
        assert f'<td class="mono">{scenario.seed}</td>' in html
        assert scenario.input_fingerprint[:16] in html
    assert escape(software_version()) in html
    for v in Vulnerability.objects.filter(site=analysed.site):
        assert f'<th scope="row">{v.volume_class.label}</th><td>1 or more</td>' in html
    foj = library.get("thesis-foj")
    table = html.split('id="materials"', 1)[1].split("</table>", 1)[0]
    for field in ("a1", "a2", "b1", "b2", "q1", "q2", "break_ratio", "kna", "et05"):
        assert f'<th scope="row">{field}</th>' in table, field
    assert "<td>0.0042</td>" in table and f"<td>{foj.b1}</td>" in table
    assert "class 3" in table and "thesis-foj + overrides" in table


def test_the_scenarios_table_is_one_landscape_page(engineer_client, analysed):
    from pypdf import PdfReader

    response = engineer_client.get(f"/api/analyses/{analysed.analysis.pk}/report.pdf")
    pages = PdfReader(io.BytesIO(response.content)).pages
    mine = [p for p in pages if "Scenarios and simulator mode" in p.extract_text()]
    assert len(mine) == 1
    page = mine[0]
    assert page.mediabox.width > page.mediabox.height  # landscape
    text = page.extract_text()
    for scenario in analysed.scenarios:  # one line each: the fingerprint is not broken
        assert scenario.input_fingerprint[:16] in text
        assert str(scenario.seed) in text
