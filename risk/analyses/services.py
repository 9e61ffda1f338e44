"""Services of the analyses: the scenario matrix and requesting an analysis.

An analysis is every volume class x fragmentation on/off x fences on/off of a site
(``risk.analyses.models``). :func:`analysis_request` creates the analysis and its scenarios;
their chunks are planned round by round and sent by the pipeline (``risk.pipeline.planning``,
``risk.pipeline.dispatch``), which also starts, cancels and resumes analyses
(``risk.pipeline.control``).
"""

from __future__ import annotations

import copy
import hashlib

from django.core.exceptions import ValidationError
from django.db import transaction

from risk.analyses.fingerprints import scenario_fingerprint, site_inputs, vulnerability_version
from risk.analyses.inputs import harm_thresholds, site_materials
from risk.analyses.models import Analysis, Scenario
from risk.analyses.rounds import StopRule
from risk.core import validators
from risk.core.services import validated_save
from risk.core.status import Status
from risk.core.stored import local_copy
from risk.sites import rasters
from risk.sites.models import Site, VolumeClass
from risk.sites.services import site_update

__all__ = [
    "BUSY",
    "AnalysisBusy",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_N_RELEASES",
    "MATRIX_KEYS",
    "analysis_request",
    "scenario_matrix",
    "scenario_seed",
    "site_materials_set",
]

#: States of an analysis that block a new one of the same site.
BUSY = (Status.QUEUED, Status.RUNNING)


class AnalysisBusy(ValidationError):
    """Another analysis of the site is queued or running."""


DEFAULT_N_RELEASES = 1000  # releases per scenario
DEFAULT_CHUNK_SIZE = 100  # releases per batch, the unit of the statistics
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
    harm_volume, harm_energy = harm_thresholds(simulation)
    try:
        stop_rule = StopRule.from_dict(simulation.get("stop_rule")).to_dict()
    except (TypeError, ValueError) as exc:
        raise ValidationError({"parameters": f"stop_rule: {exc}"}) from None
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
        mf_table=site.mf_tables.filter(is_active=True).first(),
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


def site_materials_set(
    *, site: Site, materials: dict | None, default_material=None, where: str = "parameters"
) -> Site:
    """Set a site's materials per land-cover class, all or nothing.

    ``materials``: {land-cover code: entry}, ``default_material``: an entry or None (the
    library's default, ``rockrisk-default``); an entry is a library preset name,
    ``{"material": name, "overrides": {field: value}}`` or Material fields. Checked by the
    conversion every simulation uses (``risk.analyses.inputs.site_materials``, i.e.
    ``simulator.materials.mapping_from_dict``) and against the codes present in the site's
    land-cover raster; stored as given (preset names, not their values) in
    ``parameters['materials']`` and ``parameters['default_material']``. The site becomes stale
    when they change. Raises ``ValidationError`` naming ``where``, the class and the field.
    """
    from simulator.errors import ParameterError

    materials = {str(k): v for k, v in (materials or {}).items()}
    if materials and not site.landcover:
        raise ValidationError(
            {
                "parameters": f"{where}: materials per class need a land-cover raster; the site "
                f"has none (only the default material applies)."
            }
        )
    known = rasters.landcover_classes(local_copy(site.landcover)) if site.landcover else None
    try:
        site_materials(
            {"materials": materials, "default_material": default_material},
            known_classes=known,
        )
    except ParameterError as exc:
        message = str(exc).replace("parameters['materials']", where, 1)
        raise ValidationError({"parameters": message}) from None
    parameters = copy.deepcopy(site.parameters or {})
    if materials:
        parameters["materials"] = materials
    else:
        parameters.pop("materials", None)
    if default_material is None:
        parameters.pop("default_material", None)
    else:
        parameters["default_material"] = default_material
    return site_update(site=site, parameters=parameters)
