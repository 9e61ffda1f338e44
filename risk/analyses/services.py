"""Services of the analyses: the scenario matrix and requesting an analysis.

An analysis is every volume class x fragmentation on/off x fences on/off of a site
(``risk.analyses.models``). :func:`analysis_request` creates the analysis and its scenarios;
their chunks are planned round by round and sent by the pipeline (``risk.pipeline.planning``,
``risk.pipeline.dispatch``), which also starts, cancels and resumes analyses
(``risk.pipeline.control``).
"""

from __future__ import annotations

import hashlib

from django.core.exceptions import ValidationError
from django.db import transaction

from risk.analyses.fingerprints import scenario_fingerprint, site_inputs, vulnerability_version
from risk.analyses.models import Analysis, Scenario
from risk.core import validators
from risk.core.parameters import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_N_RELEASES,
    MATRIX_KEYS,
    harm_thresholds,
    reach_settings,
    simulation_params,
)
from risk.core.rounds import StopRule, chunks_at_most
from risk.core.services import validated_save
from risk.core.status import Status
from risk.sites.models import Site, VolumeClass

__all__ = [
    "BUSY",
    "AnalysisBusy",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_N_RELEASES",
    "MATRIX_KEYS",
    "analysis_request",
    "scenario_matrix",
    "scenario_seed",
]

#: States of an analysis that block a new one of the same site.
BUSY = (Status.QUEUED, Status.RUNNING)


class AnalysisBusy(ValidationError):
    """Another analysis of the site is queued or running."""


def scenario_seed(*, site: Site, volume_class: VolumeClass, base_seed: int = 0) -> int:
    """A deterministic seed (0 <= seed < 2**62) per site and volume class.

    The four configurations of a class (fragmentation and fences on/off) share it on purpose
    (common random numbers): the same releases, perturbed the same way, so the differences
    between configurations, e.g. the risk reduction the fences buy, are not blurred by
    independent Monte Carlo noise.
    """
    text = f"rockrisk:{site.pk}:{base_seed}:{volume_class.order}:{volume_class.label}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "big") >> 2


def _fragment_count_check(site: Site, classes, simulation: dict) -> None:
    """Refuse, before anything is written, a class whose blocks could break into more
    fragments at one impact than the simulator lists (``simulator.check_fragment_count``),
    with the smallest fragment its scenarios will fly (``simulation_params``: the site's
    ``min_fragment_volume`` or its ``min_fragment_fraction`` of the class's largest block)."""
    from simulator import ParameterError, check_fragment_count

    for vc in classes:
        volumes = [float(v) for v in vc.representative_volumes]
        try:
            params, _ = simulation_params(simulation, volumes)
            check_fragment_count(max(volumes), params.min_fragment_volume)
        except ParameterError as exc:
            raise ValidationError(
                f"Site {site.name!r}, volume class {vc.label!r}: {exc}."
            ) from None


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
    # the reach laws written into every scenario, so that its results say how they were made
    simulation = {**reach_settings(simulation), **simulation}
    harm_volume, harm_energy = harm_thresholds(simulation)
    rule = StopRule.from_dict(simulation.get("stop_rule"))  # checked by site_parameters
    stop_rule = rule.to_dict()
    validators.chunks_limit_check(
        4 * len(classes) * chunks_at_most(n_releases, chunk_size, rule),
        what=f"n_releases = {n_releases} in batches of chunk_size = {chunk_size} for the "
        f"{4 * len(classes)} scenarios of {len(classes)} volume classes",
    )
    _fragment_count_check(site, classes, simulation)
    inputs = site_inputs(site)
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
                    chunks_total=0,
                    tracking=str(simulation.get("tracking", "bounded")),
                    harm_volume_m3=harm_volume,
                    harm_energy_kj=harm_energy,
                    stop_rule=stop_rule,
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
def analysis_request(
    *, site: Site, user=None, trigger: str = "manual", force_full: bool = False
) -> Analysis:
    """Create an analysis of ``site`` with its scenario matrix (queued, no chunks yet).

    Every volume class x fragmentation on/off x fences on/off is one scenario of up to
    ``parameters['n_releases']`` releases in batches of ``parameters['chunk_size']``. Nothing
    is sent here: the pipeline plans the rounds and dispatches the chunks
    (``risk.pipeline.control.analysis_start``). Clears the site's staleness (its reasons are
    kept on the analysis). Refused while another analysis of the site is queued or running.
    """
    site = Site.objects.select_for_update().get(pk=site.pk)
    busy = site.analyses.filter(status__in=BUSY).first()
    if busy is not None:
        raise AnalysisBusy(
            f"Analysis {busy.pk} of site {site.name!r} is still {busy.status}; wait for it to "
            f"finish or cancel it."
        )
    scenarios = scenario_matrix(site=site)
    analysis = Analysis(
        site=site,
        status=Status.QUEUED,
        requested_by=user if getattr(user, "is_authenticated", False) else None,
        mf_table=site.mf_tables.active(),
        vulnerability_version=vulnerability_version(site=site),
        trigger=trigger,
        reasons=list(site.stale_reasons or []),
        force_full=bool(force_full),
    )
    validated_save(analysis)
    for scenario in scenarios:
        scenario.analysis = analysis
        # the matrix is unique by construction; the database enforces it anyway
        scenario.full_clean(validate_constraints=False)
    Scenario.objects.bulk_create(scenarios)
    Site.objects.filter(pk=site.pk).update(stale=False, stale_reasons=[])
    site.stale, site.stale_reasons = False, []
    return analysis

