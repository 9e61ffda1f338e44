"""The risk map in a real browser: Playwright (sync API) driving Debian's headless Chromium
against pytest-django's live server, with a small analysed site (tests/frontend/conftest.py).

Every test records the page's requests (none may go to a host other than the live server),
its console errors and uncaught exceptions (there must be none), and saves a screenshot into
artifacts/. The colours the map must show are computed from the API's JSON with the page's own
scale function (``/static/frontend/scale.js``, imported into the page).
"""

from __future__ import annotations

from urllib.parse import urlsplit

import pytest

from tests.frontend.browser import (
    PASSWORDS,
    api,
    assert_colours_match_api,
    click_path,
    drawn_sections,
    open_map,
    ratio_colors,
    screenshot,
    wait_for_config,
)
from tests.frontend.conftest import CLASSES, SECTIONS, build_analysed_site

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]


@pytest.fixture
def analysed(media_root, tmp_path, users):
    return build_analysed_site(tmp_path)


def panel_numbers(page) -> dict:
    return page.evaluate(
        """() => ({
            section: document.getElementById("qra-table").dataset.sectionId,
            total: Number(document.getElementById("qra-total").dataset.risk),
            individual: Number(document.getElementById("qra-individual").dataset.risk),
            individualLabel: document.getElementById("qra-individual-label").textContent,
            zone: document.getElementById("qra-acceptability").dataset.zone,
            zoneText: document.getElementById("qra-acceptability").textContent,
            zoneLabel: document.getElementById("qra-acceptability-label").textContent,
            rows: [...document.querySelectorAll("#qra-table tbody tr")].map((tr) => {
                const cell = (field) => tr.querySelector(`[data-field=${field}]`);
                const value = (field) => Number(cell(field).dataset.value);
                return {
                    volume_class: Number(tr.dataset.volumeClass),
                    risk: value("risk"),
                    annual_frequency: value("annual_frequency"),
                    reach_probability: value("reach_probability"),
                };
            }),
        })"""
    )


def assert_panel_matches(page, section: dict) -> None:
    numbers = panel_numbers(page)
    assert numbers["section"] == str(section["section_id"])
    assert numbers["total"] == pytest.approx(section["total_risk"], rel=1e-12)
    # the individual risk of one person is labelled as such, beside the all-visitors total
    assert numbers["individual"] == pytest.approx(section["individual_risk"], rel=1e-12)
    assert numbers["individualLabel"].startswith("Annual individual risk (one person, ")
    # and where its interval lies against the site's lines, as the QRA reads it
    read = section["acceptability"]
    assert numbers["zone"] == read["zone"] and numbers["zoneText"] == read["text"]
    assert numbers["zoneLabel"].startswith(
        f"Against the lines {read['lower_line']:.0e} and ".replace("e-0", "e-")
    )
    assert len(numbers["rows"]) == len(section["classes"]) == len(CLASSES)
    for row, expected in zip(numbers["rows"], section["classes"], strict=True):
        assert row["volume_class"] == expected["volume_class"]
        assert row["risk"] == pytest.approx(expected["risk"], rel=1e-12)
        assert row["annual_frequency"] == pytest.approx(expected["annual_frequency"], rel=1e-12)
        assert row["reach_probability"] == pytest.approx(expected["reach_probability"], rel=1e-12)


# --------------------------------------------------------------------------------------------
def test_anonymous_visit_goes_to_login_then_the_form_logs_in(new_page, live_server, analysed):
    page, _log = new_page()
    map_path = f"/sites/{analysed.site.pk}/"
    page.goto(f"{live_server.url}{map_path}")
    assert urlsplit(page.url).path == "/accounts/login/"
    assert f"next={map_path}" in page.url
    screenshot(page, "login")

    # log in through the form: back to the page asked for
    page.get_by_label("Username").fill("engineer")
    page.get_by_label("Password").fill(PASSWORDS["engineer"])
    page.get_by_role("button", name="Log in").click()
    page.wait_for_url(f"{live_server.url}{map_path}")
    page.wait_for_selector("body[data-ready=true]")

    # the site list: last analysis and its status, a link to the map
    page.goto(f"{live_server.url}/")
    row = page.locator(f"tr[data-site-id='{analysed.site.pk}']")
    row.wait_for()
    assert "Testhang" in row.inner_text()
    assert row.locator("[data-status]").get_attribute("data-status") == "done"
    screenshot(page, "site-list")
    row.get_by_role("link", name="Open the map of Testhang").click()
    page.wait_for_url(f"{live_server.url}{map_path}")


def test_map_colours_sections_by_the_api_risk(new_page, live_server, analysed):
    page, log = new_page()
    open_map(page, live_server, analysed.site)
    qra = api(page, f"/api/sites/{analysed.site.pk}/qra/?fragmentation=1&fences=0")
    colours = assert_colours_match_api(page, qra)
    assert len(set(colours.values())) == len(SECTIONS)  # three risks, three colours
    assert float(page.locator("#site-total").get_attribute("data-risk")) == pytest.approx(
        qra["total_risk"], rel=1e-12
    )
    # the legend marks the two acceptability thresholds
    thresholds = page.locator(".legend-threshold").evaluate_all(
        "(els) => els.map((el) => Number(el.dataset.threshold))"
    )
    assert sorted(thresholds) == [1e-6, 1e-4]

    # the hillshade loaded from the app and lies under the sections
    hillshade = page.locator("img.hillshade")
    assert hillshade.evaluate("(img) => img.complete && img.naturalWidth > 0")
    box = hillshade.bounding_box()
    for path in page.locator("path[data-section-id]").all():
        inner = path.bounding_box()
        assert box["x"] <= inner["x"] and inner["x"] + inner["width"] <= box["x"] + box["width"]
        assert box["y"] <= inner["y"] and inner["y"] + inner["height"] <= box["y"] + box["height"]
    assert any("/maps/sites/" in url and "hillshade.png" in url for url in log.requests)
    screenshot(page, "map")


def test_fences_switch_recolours_and_updates_the_panel(new_page, live_server, analysed):
    page, log = new_page()
    open_map(page, live_server, analysed.site)
    site = analysed.site.pk
    without = api(page, f"/api/sites/{site}/qra/?fragmentation=1&fences=0")
    with_fences = api(page, f"/api/sites/{site}/qra/?fragmentation=1&fences=1")
    before = assert_colours_match_api(page, without)

    section_a = analysed.sections[0]
    page.locator(f"#section-list button[data-section-id='{section_a.pk}']").click()
    page.wait_for_selector(f"#qra-table[data-section-id='{section_a.pk}']")
    by_id = {s["section_id"]: s for s in without["sections"]}
    assert_panel_matches(page, by_id[section_a.pk])

    qra_requests = sum("/qra/" in url for url in log.requests)
    page.get_by_label("Fences in place").check()
    wait_for_config(page, "fragmentation=1&fences=1")
    after = assert_colours_match_api(page, with_fences)
    changed = [sid for sid in before if before[sid] != after[sid]]
    assert str(section_a.pk) in changed and str(analysed.sections[1].pk) in changed
    by_id = {s["section_id"]: s for s in with_fences["sections"]}
    page.wait_for_function(
        "(total) => Number(document.getElementById('qra-total').dataset.risk) === total",
        arg=by_id[section_a.pk]["total_risk"],
    )
    assert_panel_matches(page, by_id[section_a.pk])
    assert (
        by_id[section_a.pk]["total_risk"]
        < {s["section_id"]: s for s in without["sections"]}[section_a.pk]["total_risk"]
    )
    # one more QRA request (the new configuration), no analysis re-run
    assert sum("/qra/" in url for url in log.requests) == qra_requests + 1
    assert not any("/analyse/" in url for url in log.requests)
    screenshot(page, "map-fences")

    # back: served from the page's cache, colours as before
    page.get_by_label("Fences in place").uncheck()
    wait_for_config(page, "fragmentation=1&fences=0")
    assert assert_colours_match_api(page, without) == before


def test_clicking_a_section_opens_its_table_and_charts(new_page, live_server, analysed):
    page, _log = new_page()
    open_map(page, live_server, analysed.site)
    section_b = analysed.sections[1]
    click_path(page, f"path[data-section-id='{section_b.pk}']")
    page.wait_for_selector(f"#qra-table[data-section-id='{section_b.pk}']")
    assert page.locator("#panel").is_visible()
    assert page.locator("#panel-title").inner_text() == section_b.name
    qra = api(page, f"/api/sites/{analysed.site.pk}/qra/?fragmentation=1&fences=0")
    section = next(s for s in qra["sections"] if s["section_id"] == section_b.pk)
    assert_panel_matches(page, section)
    assert section["total_risk"] == pytest.approx(sum(c["risk"] for c in section["classes"]))
    # three charts drawn
    for chart in ("chart-risk", "chart-fragments", "chart-width"):
        size = page.locator(f"#{chart}").evaluate("(c) => [c.width, c.height]")
        assert size[0] > 0 and size[1] > 0
    screenshot(page, "section-panel")
    page.keyboard.press("Escape")
    assert page.locator("#panel").is_hidden()

    # the same from the keyboard: a section path takes the focus, Enter opens its table
    section_a = analysed.sections[0]
    page.locator(f"path[data-section-id='{section_a.pk}']").focus()
    page.keyboard.press("Enter")
    page.wait_for_selector(f"#qra-table[data-section-id='{section_a.pk}']")
    assert page.locator("#panel-title").inner_text() == section_a.name


def assert_zones_drawn(page, qra: dict) -> None:
    """The "lines" colour mode: each path coloured by its zone as the API reads it
    (``risk.qra.acceptability``) for the configuration shown, and the legend names every
    zone."""
    page.get_by_label("Individual risk against the lines").check()
    page.wait_for_selector("path[data-section-id][data-mode='lines']", state="attached")
    page.wait_for_selector("body[data-loading=false]")
    zones = page.evaluate(
        """async () => {
            const scale = await import("/static/frontend/scale.js");
            return Object.fromEntries([...document.querySelectorAll("path[data-section-id]")].map(
                (el) => [el.dataset.sectionId, {
                    zone: el.dataset.zone, stroke: el.getAttribute("stroke"),
                    expected: scale.zoneColor(el.dataset.zone),
                }]));
        }"""
    )
    assert set(zones) == {str(a["section_id"]) for a in qra["sections"]}
    for a in qra["sections"]:
        drawn_zone = zones[str(a["section_id"])]
        assert drawn_zone["zone"] == a["acceptability"]["zone"]
        assert drawn_zone["stroke"] == drawn_zone["expected"] != "#8c8c8c"
    legend = page.locator("#section-legend").inner_text()
    assert "against the lines 1e-6 and 1e-4 /yr, per section" in legend
    zone_texts = ("negligible", "broadly acceptable", "tolerable if ALARP", "intolerable")
    for text in (*zone_texts, "undecided", "lower bound"):
        assert text in legend


def test_compare_view_layers_and_keyboard(new_page, live_server, analysed):
    page, _log = new_page()
    open_map(page, live_server, analysed.site)
    site = analysed.site.pk

    # keyboard: the fragmentation switch is reachable and toggles with Space
    page.get_by_label("Fragmentation").focus()
    page.keyboard.press("Space")
    wait_for_config(page, "fragmentation=0&fences=0")
    page.keyboard.press("Space")
    wait_for_config(page, "fragmentation=1&fences=0")

    # compare view: with / without fences, fragmental
    page.get_by_label("Ratio with / without fences").check()
    page.wait_for_selector("path[data-section-id][data-mode='ratio-fences']", state="attached")
    page.wait_for_selector("body[data-loading=false]")
    with_fences = api(page, f"/api/sites/{site}/qra/?fragmentation=1&fences=1")
    without = api(page, f"/api/sites/{site}/qra/?fragmentation=1&fences=0")
    pairs = {
        str(a["section_id"]): (a["total_risk"], b["total_risk"])
        for a, b in zip(with_fences["sections"], without["sections"], strict=True)
    }
    ids = sorted(pairs)
    expected = dict(zip(ids, ratio_colors(page, [pairs[i] for i in ids]), strict=True))
    drawn = drawn_sections(page)
    for sid in ids:
        assert float(drawn[sid]["ratio"]) == pytest.approx(expected[sid]["ratio"], rel=1e-12)
        assert drawn[sid]["stroke"] == expected[sid]["color"]
    assert float(drawn[str(analysed.sections[0].pk)]["ratio"]) < 1  # the fence helps

    # the sections against the acceptability lines, then back to the ratio view
    assert_zones_drawn(page, without)
    page.get_by_label("Ratio with / without fences").check()
    page.wait_for_selector("path[data-section-id][data-mode='ratio-fences']", state="attached")

    # fences popup: capacity (kJ) and height (m)
    click_path(page, "path[data-fence-id]")
    popup = page.locator(".leaflet-popup-content")
    popup.wait_for()
    assert "1000 kJ" in popup.inner_text() and "3.5 m" in popup.inner_text()

    # deposits, clustered
    page.get_by_label("Deposits (clustered, size by volume)").check()
    page.wait_for_selector(".marker-cluster, .deposit-icon")

    # a raster with its legend in kJ; the percentiles first in the menu, P95 first of them
    kinds = page.get_by_label("Raster", exact=True).locator("option")
    assert kinds.all_text_contents()[1:3] == ["P95 kinetic energy (kJ)", "P50 kinetic energy (kJ)"]
    assert "Kinetic energy, largest seen (kJ)" in kinds.all_text_contents()
    page.get_by_label("Raster", exact=True).select_option("energy_p95")
    page.wait_for_selector("img.raster-overlay[data-kind='energy_p95']")
    assert "kJ" in page.locator("#raster-legend").inner_text()
    page.get_by_label("Raster", exact=True).select_option("max_energy_kj")
    page.wait_for_selector("img.raster-overlay[data-kind='max_energy_kj']")
    assert "kJ" in page.locator("#raster-legend").inner_text()

    # the site's deposit statistics
    page.get_by_role("button", name="Deposit statistics (RBSD, runout)").click()
    page.wait_for_selector("#panel-site:not([hidden])")
    releases = int(page.locator("#panel-site-summary").get_attribute("data-releases"))
    volume_class = page.get_by_label("Volume class (rasters, deposits)").input_value()
    assert volume_class == str(analysed.scenarios[0].volume_class_id)
    stats = api(
        page,
        f"/api/sites/{site}/deposit-statistics/?fragmentation=1&fences=0"
        f"&volume_class={volume_class}",
    )
    assert releases == stats["releases"] > 0  # every release, not the sample of points
    screenshot(page, "map-compare-layers")


def test_tablet_layout_keeps_the_map_usable(new_page, live_server, analysed):
    page, _log = new_page(width=768, height=1024)
    open_map(page, live_server, analysed.site)
    toggle = page.get_by_role("button", name="Controls")
    assert toggle.is_visible() and toggle.get_attribute("aria-expanded") == "false"
    map_box = page.locator("#map").bounding_box()
    assert map_box["width"] >= 700 and map_box["height"] >= 800
    toggle.click()
    assert page.get_by_label("Fences in place").is_visible()
    screenshot(page, "tablet")


def test_admin_starts_an_analysis_and_sees_its_progress(
    new_page, live_server, analysed, broker_queue
):
    """The POST is real (CSRF, permissions, services, the hand-off to Celery): the chunks are
    published to the real broker, on the test's own queue, which no worker consumes, so the
    test moves the progress itself. Progress comes from polling the API. The state waited for
    is the stable one (running: handed to the workers), not a transient one a poll can overwrite."""
    from risk import models
    from risk.core.status import Status

    page, log = new_page()
    open_map(page, live_server, analysed.site, username="admin")
    page.get_by_label("Full re-run").check()  # the site did not change: simulate anyway
    page.get_by_role("button", name="Start analysis").click()
    page.wait_for_selector("#analysis[data-status=running]")
    progress = page.locator("#analysis-progress")
    assert progress.is_visible()
    assert "Started: estimated" in page.locator("#analysis-estimate").inner_text()
    analysis = models.Analysis.objects.filter(site=analysed.site).order_by("-id").first()
    assert analysis.pk != analysed.analysis.pk and analysis.force_full
    assert page.locator("#analysis").get_attribute("data-analysis-id") == str(analysis.pk)
    sent = sorted(broker_queue.args("risk.run_chunk"))
    assert sent and sent == sorted(
        models.Chunk.objects.filter(scenario__analysis=analysis, status=Status.SENT).values_list(
            "id", flat=True
        )
    )
    # half of every scenario's releases done: the poll shows it
    for scenario in models.Scenario.objects.filter(analysis=analysis):
        models.Scenario.objects.filter(pk=scenario.pk).update(
            releases_done=scenario.n_releases // 2
        )
    page.wait_for_function("() => document.getElementById('analysis-progress').value === 50")
    assert any(url.endswith(f"/api/analyses/{analysis.pk}/") for url in log.requests)
    screenshot(page, "analysis-progress")
    # the admin cancels it: the map keeps the previous results
    page.get_by_role("button", name="Cancel analysis").click()
    page.wait_for_selector("#analysis[data-status=cancelled]")
    assert "previous results" in page.locator("#analysis-estimate").inner_text()
    # which analysis was cancelled and which one the map shows
    status = page.locator("#analysis-status").inner_text()
    assert status.startswith(
        f"Analysis #{analysis.pk} cancelled; showing analysis #{analysed.analysis.pk} of "
    ), status
    # the API reports the share really done, not 1.0
    assert api(page, f"/api/analyses/{analysis.pk}/")["progress"]["fraction"] == 0.5
    analysis.refresh_from_db()
    assert analysis.status == Status.CANCELLED
    assert not models.Chunk.objects.filter(
        scenario__analysis=analysis, status__in=[Status.QUEUED, Status.SENT]
    ).exists()
    assert models.Analysis.objects.filter(site=analysed.site).latest_done() == analysed.analysis


def test_a_new_mf_version_says_the_risk_was_recomputed(new_page, live_server, analysed):
    """Activating an MF version changes the risk at once (the QRA reads it live): the map says
    so, with the version and the time, and does not call its results out of date."""
    from risk.sites import services

    classes = list(analysed.site.volume_classes.order_by("order"))
    table = services.mf_table_create(
        site=analysed.site,
        frequencies={vc: 2 * n for vc, (*_rest, n, _v) in zip(classes, CLASSES, strict=True)},
        activate=True,
    )
    page, _ = new_page()
    open_map(page, live_server, analysed.site)
    qra = api(page, f"/api/sites/{analysed.site.pk}/qra/?fragmentation=1&fences=0")
    assert qra["mf_table"]["version"] == table.version
    assert_colours_match_api(page, qra)
    status = page.locator("#analysis-status").inner_text()
    assert status.startswith(f"Risk recomputed with MF table v{table.version} at "), status
    assert f"analysis #{analysed.analysis.pk} of" in status
    assert "out of date" not in page.locator("#config-note").inner_text()
    # a change that needs a simulation still says so
    services.site_mark_stale(analysed.site, "fence moved")
    page.reload()
    page.wait_for_selector("body[data-ready=true]")
    assert "out of date" in page.locator("#config-note").inner_text()


def test_start_without_a_change_reuses_every_scenario_at_once(
    new_page, live_server, analysed, broker_queue
):
    """The site did not change since its analysis (an MF change, say): the manual start
    re-uses every scenario (no chunk sent) and is done at once."""
    from risk import models

    page, _ = new_page()
    open_map(page, live_server, analysed.site, username="admin")
    page.get_by_role("button", name="Start analysis").click()
    old = analysed.analysis.pk
    page.wait_for_function(
        "(old) => { const a = document.getElementById('analysis');"
        " return a.dataset.analysisId !== String(old) && a.dataset.status === 'done'; }",
        arg=old,
    )
    analysis = models.Analysis.objects.filter(site=analysed.site).order_by("-id").first()
    assert analysis.pk != analysed.analysis.pk
    scenarios = list(analysis.scenarios.all())
    assert scenarios and all(s.reused_from_id for s in scenarios)
    assert broker_queue.args("risk.run_chunk") == []


def test_an_analysis_over_the_ceiling_asks_for_a_confirmation(
    new_page, live_server, analysed, broker_queue, settings
):
    from risk import models

    settings.ROCKRISK_ESTIMATE_CONFIRM_S = 0  # every estimate is above it
    page, _ = new_page()
    open_map(page, live_server, analysed.site, username="admin")
    page.get_by_label("Full re-run").check()
    page.get_by_role("button", name="Start analysis").click()
    page.wait_for_selector("#analysis[data-status=needs-confirmation]")
    assert "confirm to start" in page.locator("#analysis-estimate").inner_text()
    assert models.Analysis.objects.filter(site=analysed.site).count() == 1  # nothing started
    page.get_by_role("button", name="Start anyway").click()
    page.wait_for_selector("#analysis[data-status=running]")
    assert models.Analysis.objects.filter(site=analysed.site).count() == 2
    assert broker_queue.args("risk.run_chunk")


def test_the_raster_legend_says_when_the_maps_are_an_allocation_mixture(
    new_page, live_server, analysed
):
    """Under a non-proportional release allocation the rasters are the allocation's mixture
    of source cells, not the site's (ADR 0017): the legend says so; proportional says nothing."""
    from risk.analyses.allocation import MIXTURE_NOTE

    page, _log = new_page()
    open_map(page, live_server, analysed.site)
    page.get_by_label("Raster", exact=True).select_option("max_energy_kj")
    page.wait_for_selector("img.raster-overlay[data-kind='max_energy_kj']:not(.raster-loading)")
    assert page.locator("#raster-legend .legend-maps-note").count() == 0
    for scenario in analysed.scenarios:
        scenario.parameters = {**(scenario.parameters or {}), "release_allocation": "compromise"}
        scenario.save(update_fields=["parameters"])
    open_map(page, live_server, analysed.site)
    page.get_by_label("Raster", exact=True).select_option("max_energy_kj")
    page.wait_for_selector("img.raster-overlay[data-kind='max_energy_kj']:not(.raster-loading)")
    note = page.locator("#raster-legend .legend-maps-note")
    note.wait_for()
    assert note.text_content() == MIXTURE_NOTE
