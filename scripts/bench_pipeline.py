"""Pipeline benchmark: the demo site's whole scenario matrix with 1 and with 2 Celery worker
processes (wall time, speed-up), and the QRA endpoint for a site with 100 trail sections
(median latency over repeated requests). Run through `make bench` (it sets up a database).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("DJANGO_SETTINGS_MODULE", "rockrisk.settings.local")

import django  # noqa: E402

django.setup()

from celery_workers import start_workers, stop_workers  # noqa: E402
from django.core.management import call_command  # noqa: E402
from django.test import Client  # noqa: E402

from risk.analyses.models import Analysis  # noqa: E402
from risk.core.status import Status  # noqa: E402
from risk.pipeline import control  # noqa: E402
from risk.sites import services as site_services  # noqa: E402
from risk.sites.models import Site  # noqa: E402
from rockrisk.celery import app  # noqa: E402


def analyse(site: Site) -> tuple[float, Analysis]:
    """Start a full analysis (every scenario simulated again: no re-use) and wait for it; the
    time counts from the start request (the cost pilot included)."""
    started = time.perf_counter()
    analysis = control.analysis_start(site=site, confirm=True, force_full=True)
    while True:
        analysis.refresh_from_db()
        if analysis.status in (Status.DONE, Status.FAILED, Status.CANCELLED):
            break
        time.sleep(0.2)
    if analysis.status != Status.DONE:
        raise RuntimeError(f"analysis failed: {analysis.error}")
    return time.perf_counter() - started, analysis


def bench_matrix() -> dict:
    with app.connection_for_write() as conn:
        conn.default_channel.queue_purge("celery")
    call_command("demo_site", verbosity=0)
    site = Site.objects.get(slug="demo")
    results = {}
    for n in (1, 2):
        procs = start_workers(n)
        try:
            wall, analysis = analyse(site)
        finally:
            stop_workers(procs)
        chunks = analysis.scenarios.values_list("chunks_total", flat=True)
        results[f"{n}_workers_s"] = wall
        results["scenarios"] = analysis.scenarios.count()
        results["chunks"] = sum(chunks)
        print(f"    demo matrix, {n} worker(s): {wall:7.1f} s")
    results["speedup"] = results["1_workers_s"] / results["2_workers_s"]
    print(f"    speed-up with 2 workers: {results['speedup']:.2f}x (target >= 1.8)")
    return results


def bench_qra_endpoint(n_sections: int = 100, repeats: int = 30) -> dict:
    from django.contrib.auth import get_user_model
    from django.contrib.gis.geos import LineString

    site = Site.objects.get(slug="demo")
    xmin, ymin, xmax, ymax = site.extent.extent
    y = ymin + 0.55 * (ymax - ymin)
    existing = site.trail_sections.count()
    step = (xmax - xmin - 20) / (n_sections - existing)
    for k in range(n_sections - existing):
        x0 = xmin + 10 + k * step
        site_services.trail_section_create(
            site=site,
            name=f"Bench {k:03d}",
            visitors_per_day=500.0,
            geom=LineString((x0, y), (x0 + step, y), srid=site.srid),
        )
    site.parameters = dict(site.parameters, n_releases=50, chunk_size=25)
    site.save(update_fields=["parameters"])
    procs = start_workers(2)
    try:
        analyse(site)
    finally:
        stop_workers(procs)
    user, _ = get_user_model().objects.get_or_create(username="bench-engineer")
    client = Client()
    client.force_login(user)
    url = f"/api/sites/{site.pk}/qra/?fragmentation=1&fences=1"
    client.get(url)  # warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        response = client.get(url)
        times.append((time.perf_counter() - t0) * 1e3)
        assert response.status_code == 200, response.content[:200]
    sections = len(response.json()["sections"])
    median = statistics.median(times)
    print(
        f"    QRA endpoint, {sections} sections: median {median:.1f} ms, "
        f"p90 {sorted(times)[int(0.9 * len(times))]:.1f} ms (target < 200 ms)"
    )
    return {"sections": sections, "median_ms": median, "all_ms": times}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="bench-results/pipeline.json")
    args = parser.parse_args()
    report = {"matrix": bench_matrix(), "qra_endpoint": bench_qra_endpoint()}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2))
    print(f"    written {args.out}")


if __name__ == "__main__":
    main()
