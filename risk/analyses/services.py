"""Services of the analyses: the scenario matrix, requesting an analysis, sending it.

An analysis is every volume class x fragmentation on/off x fences on/off of a site, each
scenario split into chunks of releases (``risk.analyses.models``). :func:`analysis_request`
creates the rows; :func:`analysis_enqueue` sends the chunks that are not done to the workers by
task name (``risk.core.queue``), after commit. Running a chunk and finishing a scenario and an
analysis is the pipeline's (``risk.pipeline.chunks``).
"""

from __future__ import annotations

import hashlib
import math

from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils import timezone

from risk.analyses.fingerprints import scenario_fingerprint, site_inputs, vulnerability_version
from risk.analyses.models import Analysis, Chunk, Scenario
from risk.core import queue, validators
from risk.core.services import validated_save
from risk.core.status import Status
from risk.sites.models import Site, VolumeClass

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_N_RELEASES",
    "MATRIX_KEYS",
    "analysis_enqueue",
    "analysis_request",
    "analysis_start",
    "scenario_matrix",
    "scenario_seed",
]

DEFAULT_N_RELEASES = 1000  # releases per scenario
DEFAULT_CHUNK_SIZE = 100  # releases per chunk: a few seconds of simulation
#: Keys of Site.parameters that configure the scenario matrix, not the simulator.
MATRIX_KEYS = ("n_releases", "chunk_size", "seed")


def scenario_seed(*, site: Site, volume_class: VolumeClass, base_seed: int = 0) -> int:
    """A deterministic seed (0 <= seed < 2**62) per site and volume class.

    The four configurations of a class (fragmentation and fences on/off) share it on purpose
    (common random numbers): the same releases, perturbed the same way, so the differences
    between configurations, e.g. the risk reduction the fences buy, are not blurred by
    independent Monte Carlo noise.
    """
    text = f"rockrisk:{site.pk}:{base_seed}:{volume_class.order}:{volume_class.label}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "big") >> 2


def scenario_matrix(*, site: Site) -> list[Scenario]:
    """The scenarios (unsaved, without analysis) an analysis of ``site`` would run now.

    Every volume class x fragmentation on/off x fences on/off, each with its
    ``input_fingerprint`` (``risk.analyses.fingerprints.scenario_fingerprint``): a scheduled
    re-run compares them with the latest done analysis to re-simulate only what changed.
    """
    classes = list(site.volume_classes.order_by("order"))
    if not classes:
        raise ValidationError(f"Site {site.name!r} has no volume classes to simulate.")
    if not site.source_areas.exists():
        raise ValidationError(f"Site {site.name!r} has no source areas to release blocks from.")
    parameters = dict(site.parameters or {})
    validators.site_parameters(parameters)
    n_releases = int(parameters.get("n_releases", DEFAULT_N_RELEASES))
    chunk_size = min(int(parameters.get("chunk_size", DEFAULT_CHUNK_SIZE)), n_releases)
    base_seed = int(parameters.get("seed", 0))
    simulation = {k: v for k, v in parameters.items() if k not in MATRIX_KEYS}
    inputs = site_inputs(site)
    n_chunks = math.ceil(n_releases / chunk_size)
    scenarios = []
    for vc in classes:
        seed = scenario_seed(site=site, volume_class=vc, base_seed=base_seed)
        for fragmentation in (False, True):
            for fences in (False, True):
                scenario = Scenario(
                    site=site,
                    volume_class=vc,
                    fragmentation=fragmentation,
                    fences=fences,
                    n_releases=n_releases,
                    seed=seed,
                    chunk_size=chunk_size,
                    parameters=simulation,
                    status=Status.QUEUED,
                    chunks_total=n_chunks,
                )
                scenario.input_fingerprint = scenario_fingerprint(
                    inputs=inputs,
                    volume_class=vc,
                    fragmentation=fragmentation,
                    fences=fences,
                    parameters=simulation,
                    n_releases=n_releases,
                    chunk_size=chunk_size,
                    seed=seed,
                )
                scenarios.append(scenario)
    return scenarios


@transaction.atomic
def analysis_request(*, site: Site, user=None, trigger: str = "manual") -> Analysis:
    """Create an analysis of ``site`` with its scenario matrix and chunks (queued).

    Every volume class x fragmentation on/off x fences on/off is one scenario of
    ``parameters['n_releases']`` releases split into chunks of ``parameters['chunk_size']``.
    Nothing is enqueued here: :func:`analysis_enqueue` sends the chunks after commit.
    Clears the site's staleness (its reasons are kept on the analysis).
    """
    site = Site.objects.select_for_update().get(pk=site.pk)
    busy = site.analyses.filter(status__in=[Status.QUEUED, Status.RUNNING]).first()
    if busy is not None:
        raise ValidationError(
            f"Analysis {busy.pk} of site {site.name!r} is still {busy.status}; wait for it to "
            f"finish."
        )
    scenarios = scenario_matrix(site=site)
    analysis = Analysis(
        site=site,
        status=Status.QUEUED,
        requested_by=user if getattr(user, "is_authenticated", False) else None,
        mf_table=site.mf_tables.filter(is_active=True).first(),
        vulnerability_version=vulnerability_version(site=site),
        trigger=trigger,
        reasons=list(site.stale_reasons or []),
    )
    validated_save(analysis)
    for scenario in scenarios:
        scenario.analysis = analysis
        # the matrix is unique by construction; the database enforces it anyway
        scenario.full_clean(validate_constraints=False)
    Scenario.objects.bulk_create(scenarios)
    chunks = []
    for scenario in scenarios:
        for index in range(scenario.chunks_total):
            start = index * scenario.chunk_size
            chunk = Chunk(
                scenario=scenario,
                index=index,
                release_start=start,
                n_releases=min(scenario.chunk_size, scenario.n_releases - start),
                status=Status.QUEUED,
            )
            chunk.full_clean(validate_constraints=False)
            chunks.append(chunk)
    Chunk.objects.bulk_create(chunks, batch_size=2000)
    Site.objects.filter(pk=site.pk).update(stale=False, stale_reasons=[])
    site.stale, site.stale_reasons = False, []
    return analysis


def analysis_enqueue(analysis_id: int) -> int:
    """Send every chunk of the analysis that is not done to the workers, after commit.

    Safe to call again (for example to resume after all workers died): chunks already done
    are not sent, and a chunk sent twice counts once. Returns the number of chunks sent.
    """
    pending = list(
        Chunk.objects.filter(scenario__analysis_id=analysis_id)
        .exclude(status=Status.DONE)
        .order_by("scenario__volume_class__lower_m3", "scenario_id", "index")
        .values_list("id", flat=True)
    )
    Analysis.objects.filter(pk=analysis_id, status=Status.QUEUED).update(
        status=Status.RUNNING, started=timezone.now()
    )
    queue.send_each(queue.RUN_CHUNK, pending)
    return len(pending)


def analysis_start(*, site: Site, user=None) -> Analysis:
    """Request an analysis and send it to the workers (after commit).

    The analysis is returned as the database holds it after the hand-off: ``running`` once the
    pipeline took it (the API's answer and the next poll then agree).
    """
    with transaction.atomic():
        analysis = analysis_request(site=site, user=user)
        analysis_enqueue(analysis.id)
        analysis.refresh_from_db()
    return analysis
