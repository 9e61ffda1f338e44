"""Storing a scenario's results: a chunk's rows, their aggregation, copies for re-used runs.

A chunk writes one ``SectionChunkResult`` per trail section (the counts and width sums of
``risk.analyses.reach``) and a sample of ``Deposit`` points; a finished scenario aggregates its
chunks into ``SectionReach`` rows and ``ScenarioRaster`` GeoTIFFs. A re-run whose scenario has
the fingerprint of a done one copies that one's rows (``scenario_results_copy``). The callers
(``risk.pipeline.chunks``, ``risk.pipeline.reruns``) hold the transactions and the row locks.
"""

from __future__ import annotations

import shutil

import numpy as np
from django.contrib.gis.geos import Point
from django.utils import timezone

from risk.analyses import reach, storage
from risk.analyses.models import (
    Chunk,
    Deposit,
    Scenario,
    ScenarioRaster,
    SectionChunkResult,
    SectionReach,
)
from risk.core.jsonkeys import json_keys
from risk.core.status import Status
from risk.sites.models import TrailSection

__all__ = [
    "DEPOSIT_SAMPLE_RELEASES",
    "RASTER_KINDS",
    "chunk_deposit_rows",
    "chunk_section_rows",
    "scenario_rasters_aggregate",
    "scenario_reach_aggregate",
    "scenario_results_copy",
]

#: Deposits are stored as points for the releases with a global index below this (per
#: scenario): enough for the map and the RBSD/runout charts without storing every fragment
#: of every release. The rasters hold the deposits of all releases.
DEPOSIT_SAMPLE_RELEASES = 25

RASTER_KINDS = {
    # kind: (array in SimulationResult.rasters, unit shown, scale from SI)
    "passages": ("passages", "fragment passages", 1.0),
    "reach_probability": ("reach_count", "share of releases", None),
    "max_energy_kj": ("max_energy", "kJ", 1e-3),
    "max_height_m": ("max_height", "m", 1.0),
    "deposit_count": ("deposit_count", "fragments", 1.0),
    "deposit_volume": ("deposit_volume", "m3", 1.0),
}


def chunk_section_rows(
    result, sections: list[TrailSection], chunk: Chunk
) -> list[SectionChunkResult]:
    """One unsaved row per trail section (in the order of the simulator's control lines)."""
    rows = []
    for line_index, section in enumerate(sections):
        counts, width_sums = reach.section_reach_counts(
            result.crossings, line_index, chunk.release_start, chunk.n_releases
        )
        rows.append(
            SectionChunkResult(
                chunk=chunk,
                section=section,
                n_releases=chunk.n_releases,
                counts=json_keys(counts),
                width_sum=json_keys(width_sums),
            )
        )
    return rows


def chunk_deposit_rows(result, scenario: Scenario, chunk: Chunk) -> list[Deposit]:
    """Unsaved deposit points of the releases below ``DEPOSIT_SAMPLE_RELEASES``."""
    deposits = result.deposits
    keep = deposits[deposits["release"] < DEPOSIT_SAMPLE_RELEASES]
    srid = scenario.site.srid
    return [
        Deposit(
            scenario=scenario,
            chunk=chunk,
            geom=Point(float(d["x"]), float(d["y"]), srid=srid),
            volume_m3=float(d["volume"]),
            release=int(d["release"]),
            generation=int(d["generation"]),
            status=int(d["status"]),
            runout_m=float(d["runout"]),
        )
        for d in keep
    ]


def scenario_reach_aggregate(scenario: Scenario, chunks: list[Chunk]) -> None:
    """Replace the scenario's SectionReach rows by the aggregate of its chunks' rows."""
    SectionReach.objects.filter(scenario=scenario).delete()
    by_section: dict[int, list[SectionChunkResult]] = {}
    for row in SectionChunkResult.objects.filter(chunk__in=chunks).order_by("chunk__index"):
        by_section.setdefault(row.section_id, []).append(row)
    reaches = []
    for section_id, rows in sorted(by_section.items()):
        counts, width_sums = reach.combine_counts((r.counts, r.width_sum) for r in rows)
        distribution, mean_width = reach.reach_distribution(counts, width_sums)
        # per chunk, in chunk order, for the confidence intervals
        chunk_reach = [
            {"n": r.n_releases, "counts": r.counts, "width_sum": r.width_sum} for r in rows
        ]
        reaches.append(
            SectionReach(
                scenario=scenario,
                section_id=section_id,
                n_releases=sum(counts.values()),
                distribution=json_keys(distribution),
                mean_width=json_keys(mean_width),
                reach_probability=min(1.0, reach.reach_probability(distribution)),
                chunk_reach=chunk_reach,
            )
        )
    SectionReach.objects.bulk_create(reaches)


def scenario_rasters_aggregate(scenario: Scenario, chunks: list[Chunk]) -> None:
    """Merge the chunks' rasters (sums, maxima) and store them as GeoTIFFs on the DEM grid,
    one ScenarioRaster row each (values in the kind's unit, ``RASTER_KINDS``)."""
    merged = storage.chunk_rasters_merged(chunks)
    n_releases = sum(c.n_releases for c in chunks)
    grid = storage.dem_grid(scenario.site)
    ScenarioRaster.objects.filter(scenario=scenario).delete()
    for kind, (source, _unit, scale) in RASTER_KINDS.items():
        if source not in merged:
            continue
        array = merged[source].astype(np.float64)
        array = array / max(n_releases, 1) if scale is None else array * scale
        ScenarioRaster.objects.create(
            scenario=scenario,
            kind=kind,
            file=storage.scenario_raster_write(scenario.pk, kind, array, grid),
            min_value=float(array.min()),
            max_value=float(array.max()),
        )


def scenario_results_copy(*, source: Scenario, target: Scenario) -> None:
    """Give ``target`` (queued, same fingerprint) the results of ``source`` (done).

    Its chunks become done without running (attempts 0, no worker); the result rows are
    copied chunk index by chunk index; the rasters' GeoTIFFs are shared.
    """
    now = timezone.now()
    new_chunks = {c.index: c.pk for c in Chunk.objects.filter(scenario=target)}
    old_index = dict(Chunk.objects.filter(scenario=source).values_list("pk", "index"))
    if sorted(new_chunks) != sorted(old_index.values()):
        raise ValueError(f"scenario {source.pk} and {target.pk} are not chunked alike")
    chunk_of = {old: new_chunks[index] for old, index in old_index.items()}

    SectionChunkResult.objects.bulk_create(
        SectionChunkResult(
            chunk_id=chunk_of[row["chunk_id"]],
            section_id=row["section_id"],
            counts=row["counts"],
            width_sum=row["width_sum"],
            n_releases=row["n_releases"],
        )
        for row in SectionChunkResult.objects.filter(chunk__scenario=source).values()
    )
    SectionReach.objects.bulk_create(
        SectionReach(
            scenario=target,
            section_id=r.section_id,
            n_releases=r.n_releases,
            distribution=r.distribution,
            mean_width=r.mean_width,
            reach_probability=r.reach_probability,
            chunk_reach=r.chunk_reach,
        )
        for r in SectionReach.objects.filter(scenario=source)
    )
    Deposit.objects.bulk_create(
        (
            Deposit(
                scenario=target,
                chunk_id=chunk_of[d.chunk_id],
                geom=d.geom,
                volume_m3=d.volume_m3,
                release=d.release,
                generation=d.generation,
                status=d.status,
                runout_m=d.runout_m,
            )
            for d in Deposit.objects.filter(scenario=source).order_by("id")
        ),
        batch_size=2000,
    )
    ScenarioRaster.objects.bulk_create(
        ScenarioRaster(
            scenario=target,
            kind=r.kind,
            file=r.file.name,
            min_value=r.min_value,
            max_value=r.max_value,
        )
        for r in ScenarioRaster.objects.filter(scenario=source)
    )
    trajectories = storage.trajectories_path(source.pk)
    if trajectories.exists():
        destination = storage.trajectories_path(target.pk)
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(trajectories, destination)

    Chunk.objects.filter(scenario=target).update(status=Status.DONE, finished=now, error="")
    Scenario.objects.filter(pk=target.pk).update(
        status=Status.DONE,
        chunks_done=len(new_chunks),
        started=now,
        finished=now,
        elapsed_s=0.0,  # nothing computed in this analysis
        reused_from=source,
    )
