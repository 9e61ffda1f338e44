"""A library of named materials, and land-cover mapping files.

Every preset is a :class:`simulator.Material` with the published values it comes from, a
citation and a note that says how those values were mapped onto our parameters and what did
not map (``docs/materials.md`` lists them all; ``docs/adr/0009`` explains the choices)::

    from simulator import materials
    materials.names()                       # every preset, sorted
    materials.get("rockyfor3d-soil4")       # a Material
    materials.preset("ramms-hard").to_json()  # name, material, source, note, published values
    mapping = materials.load_mapping("landcover.yaml")   # class code -> Material
    params = mapping.apply(SimulationParams())

Families:

``rockrisk``
    ``rockrisk-default``: the material recommended for an uncalibrated run (rolling resistance
    on, ADR 0006 law; docs/adr/0009 for the value; ``Material()``'s defaults), and
    ``rockrisk-frictionless``: rolling resistance off, the thesis/RockGIS behaviour.
``thesis``
    ``thesis-foj``: the Foj quarry calibration (Matas et al. 2020; ``scenes/foj.yaml``).
``rockyfor3d``
    The eight soil types 0-7 of Rockyfor3D (Dorren 2016). Mapping: the soil type's mean normal
    restitution Rn becomes Wyllie's multiplier, ``kna = Rn * 45^1.03`` with Wyllie's exponent
    ``knb = -1.03`` kept, so that ``K_n`` at a 45 degree incidence equals Rn (Wyllie's own
    19.5 gives K_n(45) = 0.385, Rockyfor3D's talus value 0.38). The roughness classes Rg70,
    Rg20, Rg10 (the obstacle heights a block meets in 70, 20 and 10 % of its rebounds) are
    site data in Rockyfor3D; the representative values here are ours. They become the
    material's obstacle heights ``rg70``, ``rg20``, ``rg10`` (m), drawn at the impact ending
    each flight with probabilities 0.7 / 0.2 / 0.1, each tilting the contact plane by
    atan(Rg / R) (docs/adr/0015); in the rolling regime their weighted mean is
    ``rolling_roughness`` (m), Coulomb's rolling-resistance length: an obstacle height Rg adds
    Rg / R to the rolling coefficient. Both are the size dependence Rockyfor3D gets from
    Rg / R, each in its own regime. Rockyfor3D has no rolling mode and no rolling friction (it
    rolls by short rebounds): the base ``rolling_friction`` is RockRisk's default. ``et05``,
    the roughness tilt and the fragmentation set are RockRisk's defaults (Rockyfor3D has no
    counterpart).
``ramms``
    The seven terrain categories of RAMMS::ROCKFALL (extra soft ... extra hard). RAMMS is a
    rigid-body model: Coulomb friction growing from Mu_min to Mu_max with the scar depth
    (kappa), penetration resisted by the ground's hardness (beta), a scarring drag. None of
    these is a restitution coefficient or the rolling resistance of a sphere, and the
    friction of a block that rolls without slipping does no work: the values are kept in
    ``published`` for the record and are NOT used. What maps is the hardness order: each
    category takes the normal restitution of the Rockyfor3D soil type its description
    matches (extra soft = soil 1 ... extra hard = soil 6) and RockRisk's rolling resistance.
``literature``
    Rolling-resistance presets from tan(phi_r) ranges reported for rockfall (RockRisk's default
    rebound with the literature's rolling coefficient).

A preset's ``checked`` flag says whether its published values were verified against the
source when the preset was written (``False``: transcribed, verify before quoting them).

A land-cover mapping file (YAML or JSON)::

    # class code -> material name, optionally with overrides of Material fields
    default: rockrisk-default            # optional: cells of classes not listed
    classes:
      1: rockyfor3d-soil2
      2: {material: rockyfor3d-soil5, overrides: {rolling_friction: 0.25}}
      3: {material: rockyfor3d-soil4}
      4: rockyfor3d-soil6                # the cells slope_split moves out of class 2
    slope_split:                         # optional: split a class by the DEM's slope
      2: {steeper_than_deg: 50, class: 4}

``slope_split`` (:class:`SlopeSplit`) moves the cells of a class that are steeper than a
threshold into another class before the simulation (a rock wall and a flat floor mapped as
one "hard ground" class get a material each): the slope is each cell's gradient from the DEM
(:meth:`simulator.terrain.Terrain.slope_deg`, degrees), the split is applied by
:meth:`LandCoverMapping.split_terrain` to the raster as it was read (splits do not chain),
and the new class needs its material under ``classes``.

:func:`load_mapping` validates it and raises :class:`simulator.ParameterError` naming the class
and the field at fault. An entry may also be a mapping of Material fields (``{kna: 20.0}``):
the form a site's ``parameters['materials']`` had before the library, so
:func:`mapping_from_dict` resolves a site's materials too (``risk.analyses.inputs``).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simulator.errors import ParameterError
from simulator.params import Material, SimulationParams

__all__ = ["Preset", "LandCoverMapping", "SlopeSplit", "parse_slope_split", "split_by_slope",
           "DEFAULT", "names", "get", "preset", "families", "library_json", "load_mapping",
           "mapping_from_dict", "read_mapping_file", "markdown"]

#: The recommended material of an uncalibrated run (docs/adr/0009).
DEFAULT = "rockrisk-default"

#: RockRisk's recommended rolling resistance (docs/adr/0009): mu_r = tan(phi_r), phi_r = 11.3
#: degrees, with the ADR 0006 rolling regime (hop apex <= 0.5 m).
DEFAULT_ROLLING_FRICTION = 0.2
DEFAULT_ROLLING_HOP = 0.5

#: Wyllie's exponent, and the incidence (deg) at which K_n equals a tabulated restitution.
WYLLIE_KNB = -1.03
REFERENCE_INCIDENCE_DEG = 45.0

_FIELDS = {f.name for f in dataclasses.fields(Material)}


@dataclass(frozen=True)
class Preset:
    """A named material and where its values come from.

    Attributes
    ----------
    name : str
    family : str
        ``rockrisk``, ``thesis``, ``rockyfor3d``, ``ramms`` or ``literature``.
    material : Material
    source : str
        Citation of the published values.
    note : str
        How the published values map onto the Material fields, and what does not map.
    published : dict
        The published values, under their published names (JSON-serialisable).
    checked : bool
        The published values were verified against the source when the preset was written.
    """

    name: str
    family: str
    material: Material
    source: str
    note: str
    published: dict = field(default_factory=dict)
    checked: bool = False

    def to_json(self) -> dict:
        return {"name": self.name, "family": self.family,
                "material": dataclasses.asdict(self.material), "source": self.source,
                "note": self.note, "published": self.published, "checked": self.checked}

    @classmethod
    def from_json(cls, d: dict) -> Preset:
        return cls(name=d["name"], family=d["family"], material=Material(**d["material"]),
                   source=d["source"], note=d["note"], published=dict(d.get("published", {})),
                   checked=bool(d.get("checked", False)))


def kna_from_restitution(rn: float) -> float:
    """Wyllie's multiplier giving ``K_n = rn`` at the reference incidence (45 deg) with
    ``knb = -1.03``; a tabulated Rn of 0 (a penetrable ground) gives a tiny positive kna."""
    return max(rn, 2e-5) * REFERENCE_INCIDENCE_DEG ** (-WYLLIE_KNB)


def _rg_mean(rg70: float, rg20: float, rg10: float) -> float:
    return 0.7 * rg70 + 0.2 * rg20 + 0.1 * rg10


_ROCKYFOR3D_SOURCE = ("Dorren, L.K.A. (2016). Rockyfor3D (v5.2) revealed - Transparent "
                      "description of the complete 3D rockfall model. ecorisQ paper, 32 p. "
                      "(soil types 0-7, their Rn ranges and means; the Rg70/Rg20/Rg10 "
                      "roughness classes)")

#: soil type: (description, mean Rn, Rn range, representative (Rg70, Rg20, Rg10) in m: ours)
ROCKYFOR3D_SOILS = {
    0: ("River, or swamp, or material in which a rock could penetrate completely",
        0.0, (0.0, 0.0), (0.0, 0.0, 0.0)),
    1: ("Fine soil material (depth > ~100 cm)", 0.23, (0.21, 0.25), (0.0, 0.02, 0.05)),
    2: ("Fine soil material (depth < ~100 cm), or sand/gravel mix in the valley",
        0.28, (0.25, 0.35), (0.0, 0.02, 0.05)),
    3: ("Scree (diameter < ~10 cm), or medium compact soil with small rock fragments, or "
        "forest road", 0.33, (0.30, 0.40), (0.02, 0.05, 0.10)),
    4: ("Talus slope (diameter > ~10 cm), or compact soil with large rock fragments",
        0.38, (0.30, 0.40), (0.10, 0.20, 0.40)),
    5: ("Bedrock with thin weathered material or soil cover", 0.43, (0.40, 0.50),
        (0.02, 0.05, 0.10)),
    6: ("Bedrock", 0.53, (0.50, 0.60), (0.0, 0.02, 0.05)),
    7: ("Asphalt road", 0.35, (0.30, 0.40), (0.0, 0.0, 0.02)),
}

_RAMMS_SOURCE = ("RAMMS::ROCKFALL User Manual v1.6 (WSL Institute for Snow and Avalanche "
                 "Research SLF, 2015), terrain categories; the model: Leine et al. (2014), "
                 "Multibody Syst. Dyn. 32; Caviezel et al. (2019), Earth Surf. Dynam. 7")

#: category: (Rockyfor3D soil type it is paired with, Mu_min, Mu_max, kappa, beta, drag)
RAMMS_CATEGORIES = {
    "extra-soft": (1, 0.10, 0.35, 1.00, 50.0, 0.70),
    "soft": (2, 0.20, 0.40, 1.25, 100.0, 0.80),
    "medium-soft": (3, 0.25, 0.80, 1.50, 150.0, 0.85),
    "medium": (4, 0.30, 1.40, 2.00, 175.0, 0.90),
    "medium-hard": (4, 0.35, 1.60, 2.25, 185.0, 0.95),
    "hard": (5, 0.40, 2.00, 2.50, 200.0, 1.00),
    "extra-hard": (6, 0.80, 2.00, 3.00, 200.0, 1.00),
}


def _rockrisk_default() -> Material:
    return Material(rolling_friction=DEFAULT_ROLLING_FRICTION, rolling_hop=DEFAULT_ROLLING_HOP)


def _rockrisk_presets() -> list[Preset]:
    """RockRisk's own materials: the default (rolling resistance on) and the frictionless one."""
    presets = []
    presets.append(Preset(
        name="rockrisk-default", family="rockrisk", material=_rockrisk_default(),
        source="RockRisk, docs/adr/0009 (rolling law: docs/adr/0006)",
        note=("Material() with rolling resistance on: mu_r = tan(phi_r) = 0.2 (phi_r = 11.3 "
              "deg) over hops whose apex is at most 0.5 m. Chosen on two field data sets, "
              "uncalibrated: Foj max runout 32 m (field 35.2 m; frictionless 42 m) and Authume "
              "P1 runout p10/p50/p90 36/46/53 m (field 36/41/62 m). Lower than the scree "
              "literature because the thesis rebound dissipates too (ADR 0009)."),
        published={"rolling_friction": DEFAULT_ROLLING_FRICTION,
                   "rolling_hop_m": DEFAULT_ROLLING_HOP},
        checked=True))
    presets.append(Preset(
        name="rockrisk-frictionless", family="rockrisk",
        material=Material(rolling_friction=0.0),
        source="RockRisk Material() defaults before ADR 0009 (thesis ch. 4 rebound; ADR 0003)",
        note=("The thesis/RockGIS behaviour: Wyllie's K_n (19.5, -1.03), E_t0.5 = 22.6, the "
              "Foj article's fragmentation set, roughness tilt 0.15 / 0.10 rad, rolling "
              "resistance OFF: nothing but the rebound and the roughness stops a rolling "
              "block."),
        published={}, checked=True))
    return presets


def _thesis_presets() -> list[Preset]:
    """The thesis's Foj calibration."""
    presets = []
    presets.append(Preset(
        name="thesis-foj", family="thesis",
        material=Material(kna=19.54, knb=-1.03, et05=22.6, a1=0.0031, a2=0.7562, b1=-1.6125,
                          b2=2.4875, q1=-0.5125, q2=1.0, cone_deg=83.0, slope_var=0.5,
                          aspect_var=0.1, break_ratio=0.3, rolling_friction=0.0),
        source=("Matas, G. et al. (2020). Simulation of full-scale rockfall tests with a "
                "fragmentation model. Geosciences 10(5), 168, section 5; thesis ch. 4-5; "
                "simulator/scenes/foj.yaml"),
        note=("The Foj quarry calibration (limestone blocks on a 42 deg rock plane and a "
              "compacted platform). slope_var 0.5, aspect_var 0.1 and break_ratio 0.3 are "
              "RockRisk's (the article gives none); rolling resistance off, as calibrated."),
        published={"kna": 19.54, "knb": -1.03, "Et0.5": 22.6, "na1": 0.0031, "na2": 0.7562,
                   "b1": -1.6125, "b2": 2.4875, "q1": -0.5125, "q2": 1.0, "cone_deg": 83.0},
        checked=True))
    return presets


def _rockyfor3d_presets() -> list[Preset]:
    """One preset per Rockyfor3D soil type: its Rn read as K_n, its Rg as the rolling roughness."""
    presets = []
    for soil, (desc, rn, rn_range, rg) in ROCKYFOR3D_SOILS.items():
        mean = _rg_mean(*rg)
        if soil == 0:
            mat = Material(kna=kna_from_restitution(0.0), knb=WYLLIE_KNB, rolling_friction=2.0,
                           rolling_hop=100.0)
            extra = ("Rn = 0: the block penetrates; read as K_n ~ 0 and the largest rolling "
                     "friction (2.0) over any hop (rolling_hop 100 m): it stops where it lands.")
        else:
            mat = Material(kna=round(kna_from_restitution(rn), 4), knb=WYLLIE_KNB,
                           rolling_friction=DEFAULT_ROLLING_FRICTION,
                           rolling_hop=DEFAULT_ROLLING_HOP,
                           rolling_roughness=round(mean, 4), rg70=rg[0], rg20=rg[1], rg10=rg[2])
            extra = (f"kna = {rn} * 45^1.03 = {mat.kna:g} (K_n(45 deg) = Rn); obstacle heights "
                     f"rg70/rg20/rg10 = {rg[0]:g}/{rg[1]:g}/{rg[2]:g} m drawn at the impact "
                     "ending every flight (tilt atan(h / R), docs/adr/0015); in the rolling "
                     "regime their weighted mean 0.7 Rg70 + 0.2 Rg20 + 0.1 Rg10 = "
                     f"{mat.rolling_roughness:g} m is the rolling roughness.")
        presets.append(Preset(
            name=f"rockyfor3d-soil{soil}", family="rockyfor3d", material=mat,
            source=_ROCKYFOR3D_SOURCE,
            note=(f"Soil type {soil}: {desc}. {extra} Rg values are representative (ours: "
                  "Rockyfor3D maps them per site). Not mapped: Rockyfor3D's size and speed "
                  "corrections of Rn and its Rt(Rg) law (our K_t keeps E_t0.5 = 22.6); the "
                  "rolling friction base is RockRisk's default."),
            published={"soil_type": soil, "description": desc, "Rn_mean": rn,
                       "Rn_range": list(rn_range), "Rg70_m": rg[0], "Rg20_m": rg[1],
                       "Rg10_m": rg[2], "Rg_values_are": "representative (RockRisk)"},
            checked=False))
    return presets


def _ramms_presets() -> list[Preset]:
    """One preset per RAMMS ground category: its hardness order only (see each note)."""
    presets = []
    for cat, (soil, mu_min, mu_max, kappa, beta, drag) in RAMMS_CATEGORIES.items():
        rn = ROCKYFOR3D_SOILS[soil][1]
        if cat == "medium-hard":       # between talus (4) and bedrock with cover (5)
            rn = 0.5 * (ROCKYFOR3D_SOILS[4][1] + ROCKYFOR3D_SOILS[5][1])
        mat = Material(kna=round(kna_from_restitution(rn), 4), knb=WYLLIE_KNB,
                       rolling_friction=DEFAULT_ROLLING_FRICTION, rolling_hop=DEFAULT_ROLLING_HOP)
        presets.append(Preset(
            name=f"ramms-{cat}", family="ramms", material=mat, source=_RAMMS_SOURCE,
            note=(f"Hardness order only: K_n of Rockyfor3D soil type {soil}"
                  f"{' and 5 (mean)' if cat == 'medium-hard' else ''} (Rn = {rn:g}, kna = "
                  f"{mat.kna:g}) and RockRisk's rolling resistance. NOT used: Mu_min, Mu_max "
                  "(Coulomb friction of a rigid, shaped block; it does no work on a sphere "
                  "rolling without slip), kappa and beta (friction rise with the scar depth, "
                  "ground hardness) and the scarring drag: our sphere has no penetration "
                  "depth and no slip. A velocity-dependent rolling coefficient is discussed "
                  "in ADR 0009."),
            published={"category": cat.replace("-", " "), "Mu_min": mu_min, "Mu_max": mu_max,
                       "kappa": kappa, "beta": beta, "drag": drag,
                       "paired_rockyfor3d_soil": soil},
            checked=False))
    return presets


def _literature_presets() -> list[Preset]:
    """Materials from the literature and RockRisk's ADRs (scree friction, the ADR 0006 probe)."""
    presets = []
    presets.append(Preset(
        name="literature-scree", family="literature",
        material=Material(rolling_friction=0.6, rolling_hop=DEFAULT_ROLLING_HOP),
        source=("Kirkby, M.J. & Statham, I. (1975). Surface stone movement and scree "
                "formation. J. Geology 83, 349-362; Statham, I. (1976). A scree slope rockfall "
                "model. Earth Surface Processes 1, 43-62"),
        note=("Stones travelling over scree of comparable size: dynamic friction coefficient "
              "tan(phi) about 0.6 (phi about 31 deg), rising as the stone gets smaller than "
              "the scree. On top of our rebound's own losses this stops blocks on slopes "
              "gentler than about 31 deg: an upper bound for scree, too high for hard ground."),
        published={"tan_phi_range": [0.5, 0.8]}, checked=False))
    presets.append(Preset(
        name="literature-adr0006-demo", family="literature",
        material=Material(rolling_friction=0.45, rolling_hop=1.0, slope_var=0.15,
                          aspect_var=0.10, break_ratio=0.4),
        source="RockRisk ADR 0006 (calibration probe of the synthetic demo site)",
        note=("mu_r 0.45, rolling_hop 1.0 m on a 2 m DEM with 0.5 m RMS roughness: a synthetic "
              "calibration, not a field one."),
        published={"rolling_friction": 0.45, "rolling_hop_m": 1.0}, checked=True))
    return presets


def _build() -> dict[str, Preset]:
    """Every preset by name, in the families' order; a duplicate name is an error."""
    out: dict[str, Preset] = {}
    families = (_rockrisk_presets, _thesis_presets, _rockyfor3d_presets, _ramms_presets,
                _literature_presets)
    for family in families:
        for p in family():
            if p.name in out:
                raise RuntimeError(f"duplicate preset {p.name}")
            out[p.name] = p
    return out

_LIBRARY = _build()


def names(family: str | None = None) -> list[str]:
    """Preset names, sorted (of one ``family`` if given)."""
    if family is not None and family not in families():
        raise ParameterError(f"unknown material family {family!r} (known: {families()})")
    return sorted(n for n, p in _LIBRARY.items() if family is None or p.family == family)


def families() -> list[str]:
    return sorted({p.family for p in _LIBRARY.values()})


def _unknown(name) -> ParameterError:
    close = difflib.get_close_matches(str(name), list(_LIBRARY), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return ParameterError(f"unknown material {name!r}{hint} (known: {', '.join(names())})")


def preset(name: str) -> Preset:
    """The :class:`Preset` called ``name``."""
    try:
        return _LIBRARY[name]
    except (KeyError, TypeError):
        raise _unknown(name) from None


def get(name: str) -> Material:
    """The :class:`Material` called ``name``."""
    return preset(name).material


def library_json() -> dict:
    """Every preset as JSON-serialisable dicts, by name."""
    return {n: _LIBRARY[n].to_json() for n in names()}


# --------------------------------------------------------------------------------------------
# Land-cover mapping files
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SlopeSplit:
    """The cells of land-cover class ``source`` whose DEM slope is steeper than
    ``steeper_than_deg`` (degrees, strictly) become class ``target``.

    Attributes
    ----------
    source : int
    steeper_than_deg : float
        Degrees, in (0, 90); the slope of :meth:`simulator.terrain.Terrain.slope_deg`.
    target : int
        Another class code (it needs a material in the mapping's ``classes``).
    """

    source: int
    steeper_than_deg: float
    target: int

    def to_json(self) -> dict:
        return {"steeper_than_deg": self.steeper_than_deg, "class": self.target}


def _split_entry(where: str, source: int, value) -> SlopeSplit:
    """One ``code: {steeper_than_deg: deg, class: code}`` entry of ``slope_split``."""
    if not isinstance(value, dict):
        raise ParameterError(f"{where}: expected {{steeper_than_deg: degrees, class: code}}, "
                             f"got {value!r}")
    keys = set(map(str, value))
    if keys != {"steeper_than_deg", "class"}:
        unknown, missing = sorted(keys - {"steeper_than_deg", "class"}), sorted(
            {"steeper_than_deg", "class"} - keys)
        raise ParameterError(f"{where}: expected exactly 'steeper_than_deg' and 'class'"
                             + (f"; unknown {unknown}" if unknown else "")
                             + (f"; missing {missing}" if missing else ""))
    deg = value["steeper_than_deg"]
    if isinstance(deg, bool) or not isinstance(deg, (int, float)) or not math.isfinite(deg):
        raise ParameterError(f"{where}: steeper_than_deg must be a number of degrees, got "
                             f"{deg!r}")
    if not 0.0 < deg < 90.0:
        raise ParameterError(f"{where}: steeper_than_deg = {deg!r} must be in (0, 90) degrees")
    try:
        target = _class_code(value["class"])
    except ParameterError as exc:
        raise ParameterError(f"{where}: 'class': {exc}") from None
    if target == source:
        raise ParameterError(f"{where}: 'class' must differ from the class it splits ({source})")
    return SlopeSplit(source=source, steeper_than_deg=float(deg), target=target)


def parse_slope_split(value, *, where: str = "slope_split") -> tuple:
    """The :class:`SlopeSplit` rules of a ``slope_split`` mapping ``{code: {steeper_than_deg:
    degrees, class: code}}``, sorted by source class; None or ``{}`` gives ``()``. Raises
    :class:`simulator.ParameterError` naming the class at fault: a threshold outside
    (0, 90) degrees, a class that is not an integer, a split onto itself, a class both split
    and the target of a split (splits do not chain)."""
    if value is None:
        return ()
    if not isinstance(value, dict):
        raise ParameterError(f"{where}: expected a mapping {{class code: {{steeper_than_deg: "
                             f"degrees, class: code}}}}, got {value!r}")
    rules: dict[int, SlopeSplit] = {}
    for key, entry in value.items():
        source = _class_code(key)
        if source in rules:
            raise ParameterError(f"{where}: class {source} is split twice")
        rules[source] = _split_entry(f"{where}: class {source}", source, entry)
    chained = sorted({r.target for r in rules.values()} & set(rules))
    if chained:
        raise ParameterError(f"{where}: class(es) {chained} are both split and the target of a "
                             f"split (splits apply to the raster as read, they do not chain)")
    return tuple(rules[k] for k in sorted(rules))


def split_by_slope(landcover, slope_deg, rules) -> np.ndarray:
    """A copy of ``landcover`` (int array) with each rule of ``rules`` (:class:`SlopeSplit`)
    applied: cells of ``rule.source`` whose ``slope_deg`` (degrees, same shape; NaN: no
    ground, never steeper) exceeds ``rule.steeper_than_deg`` become ``rule.target``. Every
    rule reads the classes as given (no chaining)."""
    lc = np.asarray(landcover)
    slope = np.asarray(slope_deg, dtype=np.float64)
    if lc.shape != slope.shape:
        raise ParameterError(f"split_by_slope: land cover {lc.shape} and slope {slope.shape} "
                             f"must share the grid")
    out = np.array(lc, dtype=np.int64, copy=True)
    with np.errstate(invalid="ignore"):
        for r in rules:
            out[(lc == r.source) & (slope > r.steeper_than_deg)] = r.target
    return out


@dataclass(frozen=True)
class LandCoverMapping:
    """Land-cover class code -> Material, read from a mapping file.

    Attributes
    ----------
    classes : dict[int, Material]
    labels : dict[int, str]
        The preset each class uses, with ``" + overrides"`` when some fields were overridden.
    default : Material
        For cells of classes not listed (and runs without a land-cover raster).
    default_label : str
    slope_split : tuple of SlopeSplit
        Classes split by the DEM's slope before the simulation (:meth:`split_terrain`);
        ``()``: none.
    """

    classes: dict
    labels: dict
    default: Material
    default_label: str
    slope_split: tuple = ()

    def apply(self, params: SimulationParams) -> SimulationParams:
        """A copy of ``params`` with these materials."""
        return dataclasses.replace(params, materials=dict(self.classes),
                                   default_material=self.default)

    def split_terrain(self, terrain):
        """``terrain`` with its land-cover raster split by :attr:`slope_split` (the slope of
        :meth:`simulator.terrain.Terrain.slope_deg`, degrees): a new Terrain on the same DEM;
        ``terrain`` itself when there is nothing to split (no rule or no land cover)."""
        if not self.slope_split or terrain.landcover is None:
            return terrain
        return terrain.with_landcover(split_by_slope(terrain.landcover, terrain.slope_deg(),
                                                     self.slope_split))

    def slope_split_json(self) -> dict:
        """``slope_split`` in the file's form ({code: {steeper_than_deg, class}}, str keys)."""
        return {str(r.source): r.to_json() for r in self.slope_split}

    def to_json(self) -> dict:
        out = {"default": {"label": self.default_label,
                           "material": dataclasses.asdict(self.default)},
               "classes": {str(k): {"label": self.labels[k],
                                    "material": dataclasses.asdict(m)}
                           for k, m in sorted(self.classes.items())}}
        if self.slope_split:
            out["slope_split"] = self.slope_split_json()
        return out


def _material_kwargs(where: str, value: dict) -> tuple[Material, str]:
    """A mapping of Material fields (no ``material`` key): the material those fields give."""
    bad = sorted(set(map(str, value)) - _FIELDS)
    if bad:
        raise ParameterError(f"{where}: unknown Material field(s) {bad} (give a preset name, "
                             f"{{material: name, overrides: {{...}}}} or Material fields: "
                             f"{', '.join(sorted(_FIELDS))})")
    try:
        mat = Material(**{str(k): v for k, v in value.items()})
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None
    except TypeError as exc:
        raise ParameterError(f"{where}: bad Material field: {exc}") from None
    label = "Material(" + ", ".join(f"{k}={value[k]!r}" for k in sorted(value)) + ")"
    return mat, label


def _entry(where: str, value) -> tuple[Material, str]:
    if isinstance(value, str):
        return _get_for(where, value), value
    if isinstance(value, Material):
        return value, "Material"
    if not isinstance(value, dict):
        raise ParameterError(f"{where}: expected a material name or a mapping "
                             f"{{material: name, overrides: {{field: value}}}}, got {value!r}")
    if "material" not in value and "overrides" not in value:
        return _material_kwargs(where, value)
    unknown = set(value) - {"material", "overrides"}
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {sorted(unknown)} (expected 'material' "
                             f"and optionally 'overrides')")
    if "material" not in value:
        raise ParameterError(f"{where}: 'material' (a preset name) is missing")
    name = value["material"]
    if not isinstance(name, str):
        raise ParameterError(f"{where}: 'material' must be a preset name, got {name!r}")
    base = _get_for(where, name)
    overrides = value.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise ParameterError(f"{where}: 'overrides' must be a mapping of Material fields, got "
                             f"{overrides!r}")
    if not overrides:
        return base, name
    bad = sorted(set(map(str, overrides)) - _FIELDS)
    if bad:
        raise ParameterError(f"{where}: unknown Material field(s) {bad} in overrides (fields: "
                             f"{', '.join(sorted(_FIELDS))})")
    try:
        mat = dataclasses.replace(base, **{str(k): v for k, v in overrides.items()})
    except ParameterError as exc:
        raise ParameterError(f"{where}: override {exc}") from None
    except TypeError as exc:        # e.g. a list where a number was expected
        raise ParameterError(f"{where}: bad override: {exc}") from None
    return mat, f"{name} + overrides ({', '.join(sorted(map(str, overrides)))})"


def _get_for(where: str, name: str) -> Material:
    try:
        return get(name)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


def _class_code(key) -> int:
    if isinstance(key, bool):
        raise ParameterError(f"land-cover class {key!r} is not an integer code")
    if isinstance(key, int):
        return key
    if isinstance(key, float) and key.is_integer():
        return int(key)
    if isinstance(key, str):
        try:
            return int(key.strip())
        except ValueError:
            pass
    raise ParameterError(f"land-cover class {key!r} is not an integer code")


def mapping_from_dict(d, *, where: str = "mapping", require_classes: bool = True,
                      known_classes=None) -> LandCoverMapping:
    """Validate a mapping (the parsed file, or a site's parameters) and build the materials.

    The one resolution of materials: a mapping file (:func:`load_mapping`), a site's
    ``parameters['materials']`` and ``['default_material']`` (``risk.analyses.inputs``) and
    the admin's material form all go through it. Every entry (a class or the default) is a
    preset name, ``{material: name, overrides: {field: value}}`` or a mapping of Material
    fields (``{}`` is ``Material()``).

    Parameters
    ----------
    d : dict
        ``{classes: {code: entry}, default: entry, slope_split: {code: {steeper_than_deg:
        degrees, class: code}}}`` (``default`` optional: the library's :data:`DEFAULT`;
        ``slope_split`` optional, :func:`parse_slope_split`).
    where : str
        Named first in every error (a file name, ``parameters['materials']``).
    require_classes : bool
        A mapping file must list classes; a site's parameters may list none.
    known_classes : iterable of int, optional
        The codes present in the land-cover raster: a listed class outside them is an error
        (a typo would otherwise silently leave its cells on the default), except the new
        class of a ``slope_split``, whose source must be among them.
    """
    if not isinstance(d, dict):
        raise ParameterError(f"{where}: a land-cover mapping must be a mapping with 'classes' "
                             f"(and optionally 'default', 'slope_split'), got "
                             f"{type(d).__name__}")
    unknown = set(d) - {"classes", "default", "slope_split"}
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {sorted(map(str, unknown))} (expected "
                             f"'classes' and optionally 'default', 'slope_split')")
    splits = parse_slope_split(d.get("slope_split"), where=f"{where}: slope_split")
    classes = d.get("classes")
    if classes is None and not require_classes:
        classes = {}
    if not isinstance(classes, dict) or (require_classes and not classes):
        raise ParameterError(f"{where}: 'classes' must be a non-empty mapping of land-cover "
                             f"class code -> material")
    known = None if known_classes is None else {int(c) for c in known_classes}
    targets = {r.target for r in splits}
    out, labels = {}, {}
    for key, value in classes.items():
        code = _class_code(key)
        if code in out:
            raise ParameterError(f"{where}: land-cover class {code} is listed twice")
        if known is not None and code not in known and code not in targets:
            raise ParameterError(f"{where}: class {code} is not in the land-cover raster "
                                 f"(its classes: {sorted(known)})")
        out[code], labels[code] = _entry(f"{where}: class {code}", value)
    _check_splits(where, splits, out, known)
    if "default" in d and d["default"] is not None:
        default, default_label = _entry(f"{where}: default", d["default"])
    else:
        default, default_label = get(DEFAULT), DEFAULT
    return LandCoverMapping(classes=out, labels=labels, default=default,
                            default_label=default_label, slope_split=splits)


def _check_splits(where: str, splits, classes: dict, known) -> None:
    """A split's new class needs its material; its source must be in the raster (``known``,
    when given): else the split would silently do nothing."""
    for r in splits:
        if r.target not in classes:
            raise ParameterError(f"{where}: slope_split: class {r.source} -> {r.target}: class "
                                 f"{r.target} has no material under 'classes'")
        if known is not None and r.source not in known:
            raise ParameterError(f"{where}: slope_split: class {r.source} is not in the "
                                 f"land-cover raster (its classes: {sorted(known)})")


def read_mapping_file(path) -> dict:
    """The parsed content of a mapping file (YAML, or JSON by its ``.json`` suffix), not yet
    checked (:func:`mapping_from_dict` does that)."""
    path = Path(path)
    if not path.exists():
        raise ParameterError(f"land-cover mapping file not found: {path}")
    text = path.read_text()
    try:
        if path.suffix.lower() == ".json":
            return json.loads(text)
        import yaml

        return yaml.safe_load(text)
    except Exception as exc:  # yaml.YAMLError, json.JSONDecodeError
        raise ParameterError(f"{path}: cannot parse the land-cover mapping: {exc}") from None


def load_mapping(source, *, known_classes=None) -> LandCoverMapping:
    """Read a land-cover mapping: a YAML or JSON file path, or an already parsed dict
    (``known_classes``: as :func:`mapping_from_dict`'s)."""
    if not isinstance(source, (str, Path)):
        return mapping_from_dict(source, known_classes=known_classes)
    return mapping_from_dict(read_mapping_file(source), where=str(source),
                             known_classes=known_classes)


# --------------------------------------------------------------------------------------------
# Documentation
# --------------------------------------------------------------------------------------------
_DOC_FIELDS = ("kna", "knb", "et05", "kt_size_exponent", "slope_var", "aspect_var",
               "rolling_friction", "rolling_hop", "rolling_roughness", "rg70", "rg20", "rg10",
               "deviation", "eccentricity", "break_ratio")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if v == 0.0:
            return "0"
        if abs(v) >= 1000 or abs(v) < 1e-3:
            return f"{v:.3g}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "-".join(_fmt(x) for x in v)
    return str(v)


def markdown() -> str:
    """The materials table of ``docs/materials.md`` (a test keeps the file in step)."""
    lines = ["| name | " + " | ".join(_DOC_FIELDS) + " | published values | checked |",
             "|---|" + "---|" * len(_DOC_FIELDS) + "---|---|"]
    for n in names():
        p = _LIBRARY[n]
        pub = "; ".join(f"{k} {_fmt(v)}" for k, v in p.published.items()
                        if k not in ("description", "Rg_values_are"))
        vals = " | ".join(_fmt(getattr(p.material, f)) for f in _DOC_FIELDS)
        lines.append(f"| `{n}` | {vals} | {pub or '-'} | {'yes' if p.checked else 'no'} |")
    lines.append("")
    for fam in families():
        lines.append(f"### {fam}")
        lines.append("")
        for n in names(fam):
            p = _LIBRARY[n]
            lines.append(f"- **`{n}`**: {p.note} *Source:* {p.source}.")
        lines.append("")
    return "\n".join(lines)


def _check_finite():
    for p in _LIBRARY.values():
        for k, v in dataclasses.asdict(p.material).items():
            if isinstance(v, float) and not math.isfinite(v):
                raise RuntimeError(f"{p.name}.{k} is not finite")


_check_finite()
