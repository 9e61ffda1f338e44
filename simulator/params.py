"""Simulation inputs: materials, run parameters, releases, fences and control lines.

Every value is checked on construction; a bad one raises :class:`ParameterError` naming the
value and its unit. Units are SI (m, s, kg, J, rad) except where a name says otherwise
(``cone_deg``, ``capacity_kj``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from simulator.errors import ParameterError

__all__ = ["Material", "SimulationParams", "Releases", "Fence", "ControlLine", "TRACKING_MODES",
           "MAX_FRAGMENTS_PER_BREAK", "check_fragment_count"]

#: How fragments are followed (``SimulationParams.tracking``; docs/adr/0010).
TRACKING_MODES = ("bounded", "full")

#: The most fragments one break may make, ``V / min_fragment_volume``: the fractal law lists
#: every fragment volume of a break before the bundles are formed (8 B each). ``V / v_min`` is
#: the worst case (a fractal dimension near 3); real laws make far fewer, about ``(V /
#: v_min)^(D_f / 3)``, so the bound only refuses absurd inputs (a 1e7 m3 block at the default
#: 1e-4 m3, or a 1,000 m3 one with 1e-8 m3), not the 10^4 m3 blocks the tests fly.
MAX_FRAGMENTS_PER_BREAK = 1e10


def check_fragment_count(volume_m3: float, min_fragment_volume: float) -> None:
    """Raise :class:`ParameterError` when a block of ``volume_m3`` (m3) could break into more
    than :data:`MAX_FRAGMENTS_PER_BREAK` fragments of at least ``min_fragment_volume`` (m3)
    at one impact (its list of volumes alone would take gigabytes)."""
    ratio = float(volume_m3) / float(min_fragment_volume)
    if ratio > MAX_FRAGMENTS_PER_BREAK:
        raise ParameterError(
            f"a block of {float(volume_m3):g} m3 with min_fragment_volume "
            f"{float(min_fragment_volume):g} m3 could break into {ratio:.3g} fragments at one "
            f"impact (at most {MAX_FRAGMENTS_PER_BREAK:.0e}): raise min_fragment_volume to at "
            f"least {float(volume_m3) / MAX_FRAGMENTS_PER_BREAK:.3g} m3, or use smaller blocks"
        )


def _num(name, value, lo=None, hi=None, lo_open=False, hi_open=False, unit=""):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number{unit and ' (' + unit + ')'}, "
                             f"got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    u = f" {unit}" if unit else ""
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ParameterError(f"{name} = {v}{u} must be {'>' if lo_open else '>='} {lo}{u}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ParameterError(f"{name} = {v}{u} must be {'<' if hi_open else '<='} {hi}{u}")
    return v


def _real(lo=None, hi=None, lo_open=False, hi_open=False):
    """Check of a finite number in [lo, hi] (ends open as flagged; see :func:`_num`). ``lo``
    may be a function of the params: a bound set by another value."""
    def check(params, name, value, unit):
        _num(name, value, lo(params) if callable(lo) else lo, hi, lo_open, hi_open, unit)
    return check


def _positive_int(params, name, value, unit):
    """Check of an integer >= 1."""
    if int(value) != value or value < 1:
        raise ParameterError(f"{name} must be a positive integer, got {value}")


def _int_in(lo, hi):
    """Check of an integer (not a bool) in [lo, hi]."""
    def check(params, name, value, unit):
        if isinstance(value, bool) or int(value) != value or not (lo <= value <= hi):
            raise ParameterError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return check


def _one_of(choices):
    """Check of a value among ``choices``."""
    def check(params, name, value, unit):
        if value not in choices:
            raise ParameterError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return check


def _flag(value) -> int:
    """A boolean as the kernel's int (0 or 1)."""
    return int(bool(value))


def _param(default, unit, check, kernel=float):
    """A :class:`SimulationParams` field that is declared once: its default, its unit (SI,
    "" for none), its ``check(params, name, value, unit)`` (raising :class:`ParameterError`;
    None: unchecked) and how the kernel takes it: ``float``, ``int`` or :func:`_flag` into the
    ``ParamsC`` field of the same name (``simulator/_types.pxd``), or None when the kernel
    does not take it as such (it may feed :data:`DERIVED_KERNEL_PARAMS`).

    A new kernel parameter is one such field plus its ``ParamsC`` field: ``Engine`` refuses a
    key that is no ``ParamsC`` field and a ``ParamsC`` field that has no key."""
    return field(default=default, metadata=dict(unit=unit, check=check, kernel=kernel))


#: rad, Material.deviation's default (docs/adr/0015-per-block-variability-and-obstacles.md).
DEFAULT_DEVIATION = 0.2
#: -, SimulationParams.block_sigma's default (docs/adr/0015).
DEFAULT_BLOCK_SIGMA = 0.2


@dataclass(frozen=True)
class Material:
    """Rebound and fragmentation parameters of one land-cover class.

    Rebound (thesis Eq. 4.1-4.13; Gischig et al. 2015; Wyllie 2014)
        kna, knb : K_n = kna * theta^knb, theta the incidence angle (deg) between the incident
            velocity and the roughness-perturbed surface (Wyllie: 19.5, -1.03).
        kn_max : cap on K_n (authors: 2). Where K_n > 1 would raise the kinetic energy
            (grazing incidence) the outgoing normal speed is reduced so that the total kinetic
            energy (translational + rotational) equals the incoming one.
        et05 : E_t0.5 in K_t = E_t0.5 / (E_d + E_t0.5), E_d = R v_N^2 (m^3/s^2, as in the
            authors' code: a "deformation energy" per unit mass and length, not J).
        kt_size_exponent : alpha, dimensionless, 0 <= alpha <= 3; how E_d scales with the
            block's radius: E_d = R_ref (R / R_ref)^alpha v_N^2 with R_ref = 1 m, so et05 keeps
            its unit and its meaning for a 1 m block. 1 (default): the thesis's Eq. 4.13,
            E_d = R v_N^2, bit for bit; a larger block then loses more of its tangential speed
            at the same impact speed. 0: the scale-free reading (a rigid-plastic ground's relative
            penetration delta / R, and Coulomb friction's impulse ratio, depend on v_N alone),
            which the Rockyfor3D and literature presets take (docs/adr/0019). The thesis's text
            ("proportional to the particle mass") would be 3.
        slope_var : rad; roughness slope tilt slope_var * exp(-0.05 V[m3]) * U(0,1) of the
            normal about v x z (it always turns the surface towards the block).
        aspect_var : rad; roughness aspect tilt aspect_var * U(-1,1) about the horizontal
            direction of v.
    Fragmentation (thesis 4.2.3-4.2.4, Eq. 4.14-4.20; RockGIS reading, see
    ``docs/adr/0003-fragmentation-reading.md`` and :func:`simulator.physics.fragment_volumes`)
        a1, a2 : N_a = a1 * Ek_n^a2, N_a in m^2, Ek_n in J.
        b1, b2, q1, q2 : b = b1 r + b2 (>= 1), q = q1 r + q2 (in [0, 1]), r = N_a/(I_a + N_a).
        break_ratio : the block breaks when r exceeds it (RockGIS MinAreaRatio, 0.25-0.7).
        scale_exponent : None for the scale-invariant law (L_max = q); s for the scale-variant
            one (L_max = q b^s).
    Fragment ejection
        cone_deg : aperture (full angle, deg) of the ejection cone around the rebound velocity.
        cone_limit_deg : fragment directions within this angle (deg) of the ground plane, or
            into it, are redrawn.
        energy_loss : share of the kinetic energy lost at breakage: every fragment leaves at
            the rebound speed times sqrt(1 - energy_loss) (Giacomini et al. 2009).
        spin_factor : fragment spin = spin_factor * rebound spin.
    Rolling resistance (RockRisk extension, not in the thesis; see
    ``docs/adr/0006-rolling-resistance.md``; on by default since ``docs/adr/0009``)
        rolling_friction : mu_r = tan(phi_r), dimensionless, 0 <= mu_r <= 2; default 0.2 (phi_r =
            11.3 deg, chosen on the Foj and Authume field data uncalibrated, ADR 0009); 0 switches
            it off (the thesis/RockGIS behaviour). At an impact that ends a hop in the rolling
            regime, the work of the rolling friction along that hop, W_f = mu_r m g cos(beta) d (J;
            m the mass, kg; g, m/s2; beta the local slope, from the true ground normal at the
            impact; d, m, the straight distance from the previous impact, or from the fragment's
            start), is taken from the incoming kinetic energy E_k (translational + rotational)
            before the rebound: velocity AND spin are both scaled by sqrt(1 - W_f / E_k) (a rolling
            block stays rolling; energy never rises). When W_f >= E_k the block stops there
            (STATUS_STOPPED). On a plane a rolling block gains m g d sin(beta) per hop: it
            decelerates where tan(beta) < mu_r and keeps going where tan(beta) > mu_r (less the
            rebound's own losses).
        rolling_hop : m, >= 0; the rolling (contact-like, small-hop) regime: the hop ending in
            the impact rose at most rolling_hop above the local plane,
            H = v_N^2 / (2 g cos(beta)) <= rolling_hop, v_N (m/s) the incoming speed along the
            true ground normal. Think of it as the height of the asperities a block rolls over.
            Higher hops are flight: no rolling friction; the impact that ends a flight meets an
            obstacle (rg70 ...) and deviates sideways (deviation), whatever rolling_friction.
        rolling_roughness : m, >= 0; the height of the ground's irregularities that trap small
            blocks: the rolling coefficient is rolling_friction + rolling_roughness / R (R the
            block's equivalent radius, m), so a 0.06 m fragment on ground with 5 cm
            irregularities feels +0.8 and a 1 m block +0.05. Only acts with rolling_friction > 0.
    Ground obstacles (Rockyfor3D's roughness classes, Dorren 2016; docs/adr/0015)
        rg70, rg20, rg10 : m, >= 0; the obstacle heights an impact meets with probabilities
            0.7, 0.2 and 0.1 (drawn at every impact). An obstacle of height h tilts the contact
            plane of a block of radius R (m) by atan(h / R), towards a uniform azimuth on the
            obstacle's face the block meets (the front half, about the incoming horizontal
            direction): a lumped-mass block averages the ground over a footprint of about R,
            so the same obstacle deflects and slows a small block more than a big one. All 0
            (default): off. A material with obstacles should carry rolling_roughness 0 (the
            obstacles are the size-dependent loss; the library's Rockyfor3D presets do).
    Lateral deviation after a rebound (Rockyfor3D; Bourrier et al. 2009; docs/adr/0015)
        deviation : rad, 0 <= deviation <= pi/4; after the rebound of a flight (the incoming
            hop above the rolling regime, H > rolling_hop) the velocity and spin turn about the
            true ground normal by deviation * U(-1, 1): the direction of travel deviates
            sideways, the speed, the normal speed and the energy are kept. 0: off. Default
            0.2 (+-11.5 deg, sd 6.6 deg).
    Off-centre impacts (an angular block landing on a corner or an edge; docs/adr/0020)
        eccentricity : dimensionless, 0 <= eccentricity <= 1.5; after the rebound of a flight
            the normal impulse acts at a lever arm e = eccentricity * R * U(-1, 1) (m) along
            the direction of travel, behind (> 0) or ahead of the centre: a rigid body's
            impulse P = (v_N + v_N^r) / (1 + e^2 / k^2), k^2 = 2/5 R^2, lowers the bounce to
            P - v_N and adds the spin P e / k^2 (rad/s) about n x (direction of travel), which
            the next contact turns into rolling forward or back. The energy never rises. 0
            (default): off, the kernel bit for bit.
        lever_share : dimensionless, 0 <= lever_share <= 1; for a block that carries its own
            lever scale epsilon_b (``Releases(levers=...)``: half its longest dimension over its
            volume-equivalent radius, docs/adr/0021), the off-centre law takes the lever arm
            e = lever_share * epsilon_b * R * U(-1, 1) (m) on this ground instead of
            ``eccentricity``: 1 (default) a corner's full reach, less where the ground lets a
            block land on a face (a smooth floor). Blocks without a lever scale (every
            release but an explicit ``levers``) ignore it: the kernel bit for bit.
    """

    kna: float = 19.5
    knb: float = -1.03
    kn_max: float = 2.0
    et05: float = 22.6
    kt_size_exponent: float = 1.0
    slope_var: float = 0.15
    aspect_var: float = 0.10
    a1: float = 0.0031
    a2: float = 0.7562
    b1: float = -1.6125
    b2: float = 2.4875
    q1: float = -0.5125
    q2: float = 1.0
    break_ratio: float = 0.25
    cone_deg: float = 83.0
    cone_limit_deg: float = 5.0
    energy_loss: float = 0.2
    spin_factor: float = 0.5
    scale_exponent: float | None = None
    rolling_friction: float = 0.2
    rolling_hop: float = 0.5
    rolling_roughness: float = 0.0
    rg70: float = 0.0
    rg20: float = 0.0
    rg10: float = 0.0
    deviation: float = DEFAULT_DEVIATION
    eccentricity: float = 0.0
    lever_share: float = 1.0

    def __post_init__(self):
        _num("Material.kna", self.kna, 0.0, lo_open=True)
        _num("Material.knb", self.knb, -10.0, 10.0)
        _num("Material.kn_max", self.kn_max, 0.0, 10.0, lo_open=True)
        _num("Material.et05", self.et05, 0.0, lo_open=True, unit="m^3/s^2")
        _num("Material.kt_size_exponent", self.kt_size_exponent, 0.0, 3.0)
        _num("Material.slope_var", self.slope_var, 0.0, math.pi / 2, unit="rad")
        _num("Material.aspect_var", self.aspect_var, 0.0, math.pi / 2, unit="rad")
        _num("Material.a1", self.a1, 0.0)
        _num("Material.a2", self.a2, 0.0, 5.0)
        for k in ("b1", "b2", "q1", "q2"):
            _num(f"Material.{k}", getattr(self, k))
        _num("Material.break_ratio", self.break_ratio, 0.0, 1.0, hi_open=True)
        _num("Material.cone_deg", self.cone_deg, 0.0, 180.0, lo_open=True, unit="deg")
        _num("Material.cone_limit_deg", self.cone_limit_deg, 0.0, 90.0, hi_open=True,
             unit="deg")
        _num("Material.energy_loss", self.energy_loss, 0.0, 1.0, hi_open=True)
        _num("Material.spin_factor", self.spin_factor, 0.0, 1.0)
        if self.scale_exponent is not None:
            _num("Material.scale_exponent", self.scale_exponent, 0.0, 10.0)
        _num("Material.rolling_friction", self.rolling_friction, 0.0, 2.0)   # tan(phi_r)
        _num("Material.rolling_hop", self.rolling_hop, 0.0, 100.0, unit="m")
        _num("Material.rolling_roughness", self.rolling_roughness, 0.0, 10.0, unit="m")
        for k in ("rg70", "rg20", "rg10"):
            _num(f"Material.{k}", getattr(self, k), 0.0, 10.0, unit="m")
        _num("Material.deviation", self.deviation, 0.0, math.pi / 4, unit="rad")
        _num("Material.eccentricity", self.eccentricity, 0.0, 1.5)
        _num("Material.lever_share", self.lever_share, 0.0, 1.0)

    def as_kernel_dict(self) -> dict:
        """The plain dict the kernel reads."""
        return asdict(self)


@dataclass
class SimulationParams:
    """Run parameters.

    Parameters
    ----------
    dt : float
        Base time step, s (steps near the ground; ``adaptive`` takes provably contact-free
        longer steps high above it, up to ``max_step``).
    stop_speed : float
        m/s; a block slower than this after an impact stops.
    max_impacts : int
        Impacts per lineage (fragments inherit their parent's count) before ``STATUS_LIMIT``.
    max_time : float
        s since release before ``STATUS_LIMIT``.
    contact_tolerance : float
        m; a contact ends with the block 0 <= h < tolerance above the ground.
    min_fragment_volume : float
        m3; no fragment smaller than this is generated (except a law's remainder).
    density : float
        kg/m3.
    materials : dict[int, Material]
        Land-cover class -> material; cells of other classes use ``default_material``.
    default_material : Material
    gravity : float
        m/s2.
    adaptive : bool
        Take the longer safe steps (True) or always ``dt``.
    max_step : float
        s, longest adaptive step.
    settle_height, settle_hops : float (m), int
        A block whose last ``settle_hops`` rebounds all had an apex below ``settle_height``
        above the local plane, without gaining speed over them, has settled (stopped).
    tracking : {"bounded", "full"}
        How fragments are followed (docs/adr/0010-bounded-fragment-population.md).
        ``"full"`` flies every fragment (the thesis's simulation; the Foj validation and the
        calibration use it). ``"bounded"`` (default) flies one by one every fragment at least
        its lineage's track volume: ``track_volume``, or with a fragment budget K > 0
        ``max(track_volume, V / K)``, V the released block's volume (m3); the smaller fragments
        of each break are grouped into volume bins of ratio ``bundle_ratio`` and one member of
        each bin flies for all, carrying their number as its ``weight``. Fragments flown one by
        one are bit-identical to the full simulation's; counts, passages, deposits and volumes
        are unbiased. With the default (no budget) every harmful fragment flies one by one, so
        the QRA's quantities are the full simulation's (ADR 0010); the cost then grows with
        the number of harmful fragments, about linearly with V / track_volume.
    track_volume : float
        m3, >= 0; in bounded tracking every fragment at least this big flies one by one.
        Choose it at or below the smallest fragment that can harm (the site's harm volume).
    fragment_budget : int
        K >= 0. 0 (default): no budget. K >= 1: a released block of volume V flies at most
        about ``2 K`` fragments one by one (its lineage's track volume is at least V / K, m3);
        above ``K * track_volume`` harmful fragments then fly as bundles, one path and ONE
        affected width for many: the QRA's P(X:D), W and risk of such blocks are biased low
        (ADR 0010, measured by ``manage.py tracking_report --fragment-budget K``). A site may
        trade that bias for cost; the report says so.
    bundle_ratio : float
        > 1; the volume ratio of a bundle's bin.
    particle_budget : int
        >= 1; B: a bundle that stands for less than (released volume) / B of real volume flies
        only with a probability (Russian roulette, re-weighted), so about B bundles of a
        release are in flight at a time. It applies to bundles of harmful fragments (at least
        ``track_volume``), which only a fragment budget makes (blocks above
        ``fragment_budget * track_volume``).
    dust_budget : int
        >= 1; B_d, the same for the bundles of harmless fragments (below ``track_volume``):
        their quantum is (released volume) / B_d. Dust never reaches the QRA (docs/adr/0010),
        only the linear quantities that count every fragment (passages, deposit rasters and
        histograms, the block-size and runout curves), which stay unbiased, with more variance
        the smaller B_d. It changes no fragment flown one by one.
    raster_volume : float
        m3, >= 0; the reach, maximum-energy and maximum-height rasters count fragments at least
        this big (0: all; passages and deposits always count every fragment).
    harm_split : int
        1-8; a bundle of harmful fragments (at least ``track_volume`` but below the lineage's
        track volume) flies up to this many members, each for an equal share of the bundle:
        more paths across a trail for the same count, at the cost of more particles (1: off).
    block_sigma : float
        -, 0 <= block_sigma <= 2; the log-sd of the per-block latent factor
        (docs/adr/0015-per-block-variability-and-obstacles.md): every released block draws
        once, from a hash of its own stream key, a lognormal factor ``f = exp(block_sigma Z)``
        (median 1, Z standard normal) that multiplies the rolling coefficient and divides
        E_t0.5 at every impact of its lineage (a block that rolls badly, say an angular or
        platy one, also loses more tangential speed at a rebound). Its fragments inherit it
        exactly. 0: off (factor 1, the kernel without the law). Default 0.2.
    rest_stop : bool
        The stop rule below ``stop_speed`` (docs/adr/0021). False (default): a block slower
        than ``stop_speed`` after an impact stops wherever it is (the kernel bit for bit).
        True: it stops only where it can rest, where the ground's slope beta is not steeper
        than its rolling-resistance angle, ``tan(beta) <= mu_r`` with ``mu_r`` the block's
        rolling coefficient on that ground (``rolling_friction`` times its latent factor plus
        ``rolling_roughness / R``, ADR 0006: the angle below which a rolling block slows
        down, and up to which the resisting couple holds it); on steeper ground it goes on
        (the small-hop rule still applies). On a material without rolling resistance
        (``rolling_friction`` 0) the rule is today's.
    """

    dt: float = _param(0.01, "s", _real(1e-6, 1.0))
    stop_speed: float = _param(0.5, "m/s", _real(0.0))
    max_impacts: int = _param(2000, "", _positive_int, int)
    max_time: float = _param(300.0, "s", _real(0.0, lo_open=True))
    contact_tolerance: float = _param(0.01, "m", _real(1e-6, 1.0))
    min_fragment_volume: float = _param(1e-4, "m3", _real(0.0, lo_open=True))
    density: float = _param(2650.0, "kg/m3", _real(100.0, 20000.0))
    materials: dict = field(default_factory=dict)
    default_material: Material = field(default_factory=Material)
    gravity: float = _param(9.81, "m/s2", _real(0.0, lo_open=True))
    adaptive: bool = _param(True, "", None, _flag)
    max_step: float = _param(0.5, "s", _real(lambda p: p.dt, 100.0))
    settle_height: float = _param(0.02, "m", _real(0.0))
    settle_hops: int = _param(10, "", _positive_int, int)
    tracking: str = _param("bounded", "", _one_of(TRACKING_MODES), None)
    track_volume: float = _param(1e-3, "m3", _real(0.0))
    fragment_budget: int = _param(0, "", _int_in(0, 10**7), int)
    bundle_ratio: float = _param(4.0, "", _real(1.0, 1e6, lo_open=True), None)
    particle_budget: int = _param(512, "", _int_in(1, 10**7), int)
    dust_budget: int = _param(32, "", _int_in(1, 10**7), int)
    raster_volume: float = _param(0.0, "m3", _real(0.0))
    harm_split: int = _param(1, "", _int_in(1, 8), int)
    block_sigma: float = _param(DEFAULT_BLOCK_SIGMA, "", _real(0.0, 2.0))
    rest_stop: bool = _param(False, "", None, _flag)

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Check every value (also called by :func:`simulate`, after any mutation)."""
        for f in fields(self):
            check = f.metadata.get("check")
            if check is not None:
                check(self, f.name, getattr(self, f.name), f.metadata["unit"])
        if not isinstance(self.default_material, Material):
            raise ParameterError("default_material must be a Material")
        if not isinstance(self.materials, dict):
            raise ParameterError("materials must be a dict {land-cover class: Material}")
        for k, m in self.materials.items():
            if int(k) != k:
                raise ParameterError(f"material class {k!r} is not an integer")
            if not isinstance(m, Material):
                raise ParameterError(f"materials[{k}] must be a Material, got {type(m).__name__}")

    def kernel_dict(self, fragmentation: bool, *, release_volume: float) -> dict:
        """The run parameters as the kernel takes them: one key per field of ``ParamsC``
        (``simulator/_types.pxd``), named as the field, SI units.

        Every field declared with a kernel type (:func:`_param`) goes under its own name;
        :data:`DERIVED_KERNEL_PARAMS` adds the ones computed from several values.

        Parameters
        ----------
        fragmentation : bool
            Let blocks break (the ``fragmentation`` argument of :func:`simulate`).
        release_volume : float
            m3, the total volume of one release (its blocks): bounded tracking's volume
            quanta are shares of it.
        """
        out = {f.name: f.metadata["kernel"](getattr(self, f.name)) for f in fields(self)
               if f.metadata.get("kernel") is not None}
        for name, derive in DERIVED_KERNEL_PARAMS.items():
            out[name] = derive(self, bool(fragmentation), float(release_volume))
        return out


#: ``ParamsC`` fields that are no field of :class:`SimulationParams`: each computed from the
#: params ``p``, the ``fragmentation`` flag of the run and the release's volume ``v`` (m3).
DERIVED_KERNEL_PARAMS = dict(
    fragmentation=lambda p, fragmentation, v: int(fragmentation),
    bounded=lambda p, fragmentation, v: int(p.tracking == "bounded"),
    inv_log_ratio=lambda p, fragmentation, v: 1.0 / math.log(p.bundle_ratio),    # 1/ln(ratio)
    quantum=lambda p, fragmentation, v: v / p.particle_budget,                   # m3
    dust_quantum=lambda p, fragmentation, v: v / p.dust_budget,                  # m3
)


def _vec3(name, v, unit):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be 3 finite numbers ({unit}), got {v!r}")
    return tuple(float(x) for x in a)


class Releases:
    """Where and what is released.

    Parameters
    ----------
    points : array_like of shape (n, 2)
        Source points (x, y), m. Release ``k`` starts from ``points[k % n]``.
    volumes : sequence of float
        Volumes, m3, of the blocks released together in one release (an IBSD, disaggregated
        at detachment: each block is simulated on its own, in this order).
    height : float
        m above the ground at release.
    velocity, spin : 3 floats
        Initial velocity (m/s) and angular velocity (rad/s).
    jitter : float
        m; each block starts uniformly in a disc of this radius around its source point.
    speed_jitter : float
        m/s; each velocity component is perturbed by U(-1, 1) * speed_jitter.
    spin_jitter : float
        rad/s; each spin component is perturbed by U(-1, 1) * spin_jitter.
    levers : sequence of float, optional
        -, >= 0, one per volume: each block's lever scale epsilon_b of the off-centre law
        (docs/adr/0020, 0021), for instance half its longest dimension over its
        volume-equivalent radius; its fragments inherit it. A block with epsilon_b > 0 meets
        lever arms ``Material.lever_share * epsilon_b * R * U(-1, 1)`` (m) instead of the
        material's ``eccentricity``. None (default): no block carries one.

    All perturbations come from release k's own stream, keyed by (seed, k).
    """

    def __init__(self, points, volumes=(1.0,), height=1.0, velocity=(0.0, 0.0, 0.0),
                 spin=(0.0, 0.0, 0.0), jitter=0.5, speed_jitter=0.2, spin_jitter=0.2,
                 levers=None):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim == 1 and pts.shape == (2,):
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
            raise ParameterError(f"points must be an (n, 2) array of x, y in m, got shape "
                                 f"{pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ParameterError("points must be finite (m)")
        vols = np.atleast_1d(np.asarray(volumes, dtype=np.float64))
        if vols.ndim != 1 or len(vols) == 0:
            raise ParameterError("volumes must be a non-empty list of m3")
        if not np.all(np.isfinite(vols)) or np.any(vols <= 0):
            raise ParameterError(f"every block volume must be positive and finite (m3), got "
                                 f"{vols.tolist()}")
        self.points = np.ascontiguousarray(pts)
        self.volumes = np.ascontiguousarray(vols)
        self.height = _num("height", height, 0.0, unit="m")
        self.velocity = _vec3("velocity", velocity, "m/s")
        self.spin = _vec3("spin", spin, "rad/s")
        self.jitter = _num("jitter", jitter, 0.0, unit="m")
        self.speed_jitter = _num("speed_jitter", speed_jitter, 0.0, unit="m/s")
        self.spin_jitter = _num("spin_jitter", spin_jitter, 0.0, unit="rad/s")
        self.levers = None
        if levers is not None:
            lv = np.atleast_1d(np.asarray(levers, dtype=np.float64))
            if lv.shape != vols.shape or not np.all(np.isfinite(lv)) or np.any(lv < 0):
                raise ParameterError(f"levers must be one finite lever scale >= 0 (-) per "
                                     f"volume ({len(vols)}), got {lv.tolist()}")
            self.levers = np.ascontiguousarray(lv)

    @classmethod
    def from_area(cls, polygon, n_points: int, seed: int = 0, **kwargs) -> Releases:
        """Source points spread uniformly over a polygon (m), deterministically from ``seed``.

        Parameters
        ----------
        polygon : array_like of shape (k, 2)
            Vertices (x, y), m, of a simple polygon.
        n_points : int
            Number of source points.
        """
        poly = np.asarray(polygon, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise ParameterError("polygon must be a (k >= 3, 2) array of vertices in m")
        if n_points < 1:
            raise ParameterError("n_points must be >= 1")
        rng = np.random.default_rng(seed)      # input preparation only, not the inner loop
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        out = []
        tries = 0
        while sum(len(o) for o in out) < n_points:
            cand = rng.uniform(lo, hi, size=(max(64, 2 * n_points), 2))
            out.append(cand[_inside(cand, poly)])
            tries += 1
            if tries > 1000:
                raise ParameterError("the source polygon has (almost) no area")
        pts = np.concatenate(out)[:n_points]
        return cls(pts, **kwargs)

    def kernel_dict(self) -> dict:
        return dict(points=self.points, volumes=self.volumes, height=self.height,
                    velocity=self.velocity, spin=self.spin, jitter=self.jitter,
                    speed_jitter=self.speed_jitter, spin_jitter=self.spin_jitter,
                    levers=self.levers)

    def __repr__(self):
        return (f"Releases({len(self.points)} points, volumes={self.volumes.tolist()}, "
                f"height={self.height} m)")


def _inside(p, poly):
    """Even-odd point-in-polygon test for points p (n, 2)."""
    x, y = p[:, 0], p[:, 1]
    inside = np.zeros(len(p), dtype=bool)
    xj, yj = poly[-1]
    for xi, yi in poly:
        cond = (yi > y) != (yj > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = (xj - xi) * (y - yi) / (yj - yi) + xi
        inside ^= cond & (x < xint)
        xj, yj = xi, yi
    return inside


def _polyline(name, coords):
    c = np.asarray(coords, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
        raise ParameterError(f"{name} coords must be an (n >= 2, 2) array of x, y in m, "
                             f"got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ParameterError(f"{name} coords must be finite (m)")
    if np.any(np.all(np.diff(c, axis=0) == 0, axis=1)):
        raise ParameterError(f"{name} has a zero-length segment (repeated vertex)")
    return np.ascontiguousarray(c)


class Fence:
    """A rockfall fence: a polyline (m) with a height (m) and an energy capacity (kJ).

    A block crossing it below ``height`` with kinetic energy (translational + rotational)
    under the capacity stops there; at or above the capacity it loses the capacity and goes on
    (broken through); above ``height`` it passes over. ``enabled=False`` switches it off.
    """

    def __init__(self, coords, height=3.0, capacity_kj=500.0, enabled=True, name=None):
        self.coords = _polyline("Fence", coords)
        self.height = _num("Fence.height", height, 0.0, lo_open=True, unit="m")
        self.capacity_kj = _num("Fence.capacity_kj", capacity_kj, 0.0, unit="kJ")
        self.enabled = bool(enabled)
        self.name = name

    def __repr__(self):
        return (f"Fence({len(self.coords)} vertices, height={self.height} m, "
                f"capacity={self.capacity_kj} kJ{'' if self.enabled else ', disabled'})")


class ControlLine:
    """A control line (e.g. a trail section): a polyline (m); every crossing is recorded."""

    def __init__(self, coords, name=None):
        self.coords = _polyline("ControlLine", coords)
        self.name = name

    @property
    def length(self) -> float:
        """m."""
        return float(np.sum(np.hypot(*np.diff(self.coords, axis=0).T)))

    def __repr__(self):
        return f"ControlLine({len(self.coords)} vertices, {self.length:.1f} m)"
