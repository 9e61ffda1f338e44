# cython: language_level=3
"""Shared C types of the simulator kernels, field by field with units.

Everything here is plain C data: the hot path (``_trajectory.pyx``) runs under ``nogil`` on
these structs and on typed memoryviews, never on Python objects. SI units throughout
(m, s, kg, J, rad) unless a field says otherwise.
"""

from libc.stdint cimport int8_t, int16_t, int32_t, int64_t, uint16_t, uint64_t

# Fragment end states (mirrored by simulator.STATUS_*).
cdef enum:
    ST_STOPPED = 0     # below the stop speed, or settled into small hops
    ST_FENCE = 1       # stopped by a fence
    ST_EXITED = 2      # left the DEM (outside the cell-centre hull, or over nodata)
    ST_LIMIT = 3       # reached max_impacts or max_time
    ST_BROKEN = 4      # internal only: the block broke; its fragments carry on
    ST_SPLIT = 5       # internal only: the lineage was cloned (splitting); its clones carry on

# Kernel return codes (turned into exceptions at the Python edge).
cdef enum:
    RC_OK = 0
    RC_NOMEM = 1       # malloc/realloc failed
    RC_BAD_LAW = 2     # unknown fragmentation law id

# Fragmentation laws (function-pointer table ``LAWS`` in _fragmentation.pxi).
cdef enum:
    LAW_SCALE_INVARIANT = 0   # RockGIS reading: L_max = q, D_f = 3 + ln(1-q)/ln(b)
    LAW_SCALE_VARIANT = 1     # L_max = q b^s, D_f = 3 + ln(b^s - L_max)/ln(b)


cdef struct Grid:
    const double* z          # (ny*nx) elevation, m, row 0 = north edge; NaN = nodata
    const int32_t* mat       # (ny*nx) material index per cell, or NULL (material 0 everywhere)
    int64_t nx, ny
    double x0, y0            # m, top-left corner of cell (0, 0)
    double cs, inv_cs        # m, 1/m: square cell size
    double grad_max          # -, largest |grad z| over all bilinear patches (adaptive steps)
    const double* tiles      # (nty*ntx*4) min/max dz/dx, dz/dy per tile and neighbours, or NULL
    int64_t ntx, nty, tile   # tile grid; tile = patches per tile side
    double ntx_d, nty_d      # ntx, nty as doubles (compared with tile coordinates)
    double tile_d, inv_tile  # tile and 1/tile as doubles
    int tile_pow2            # 1: tile is a power of two (x * inv_tile == x / tile exactly)
    double tile_reach        # m, tile * cs: longest horizontal move under a tile bound


cdef struct MaterialC:
    double kna, knb          # K_n = kna * theta_deg^knb (Wyllie 2014: 19.5, -1.03)
    double kn_max            # -, cap on K_n (authors: 2)
    double et05              # m^3/s^2, E_t0.5 of K_t = et05 / (E_d + et05)
    double kt_size_exponent  # -, alpha of E_d = R_ref (R / R_ref)^alpha v_N^2, R_ref = 1 m
    double slope_var         # rad, roughness: slope tilt = slope_var*exp(-0.05 V)*U(0,1)
    double aspect_var        # rad, roughness: aspect tilt = aspect_var*U(-1,1)
    double a1, a2            # N_a = a1 * Ek_n^a2 (m^2 from J)
    double b1, b2            # b = b1 r + b2, clamped to b >= 1
    double q1, q2            # q = q1 r + q2, clamped to [0, 1]
    double break_ratio       # -, breaks when r = N_a/(I_a+N_a) exceeds it
    double cos_half_cone     # -, cos(cone/2) of the ejection cone
    double sin_limit         # -, sin of the minimum angle above ground of a fragment direction
    double speed_keep        # -, fragment speed factor sqrt(1 - energy_loss)
    double spin_factor       # -, fragment spin = spin_factor * rebound spin
    double scale_exponent    # -, s of the scale-variant law (unused by the invariant law)
    double rolling_friction  # -, mu_r = tan(phi_r) of the rolling resistance (0 = off)
    double rolling_hop       # m, rolling regime: apex of the incoming hop <= rolling_hop
    double rolling_roughness  # m, adds rolling_roughness / R to mu_r (small blocks trapped)
    double rg70, rg20, rg10  # m, obstacle heights met in 70 / 20 / 10 % of impacts (0: off)
    double deviation         # rad, lateral deviation after a flight's rebound: U(-1, 1) * it
    double eccentricity      # -, lever arm of an off-centre impact over R: U(-1, 1) * it
    double lever_share       # -, share of a block's own lever scale met here (docs/adr/0021)
    int law                  # LAW_*


cdef struct ParamsC:
    double dt                # s, base time step (near the ground)
    double gravity           # m/s^2 (9.81)
    double stop_speed        # m/s
    double contact_tolerance  # m, a contact ends with the block 0 <= h < it
    double min_fragment_volume  # m^3, no smaller fragment is made (but a remainder)
    double density           # kg/m^3
    double max_time          # s, since release
    double max_step          # s, largest adaptive step
    double settle_height     # m, a hop whose apex is below this is "small"
    int64_t max_impacts      # per lineage (fragments inherit their parent's count)
    int64_t settle_hops      # consecutive small non-accelerating hops that mean "stopped"
    double raster_volume     # m^3, the reach and maxima rasters count fragments >= it
    int adaptive             # 1: safe steps longer than dt high above ground
    int fragmentation        # 1: blocks may break
    # Bounded tracking (docs/adr/0010-bounded-fragment-population.md); bounded = 0 is the full
    # simulation: every fragment flown, every weight 1.
    int bounded              # 1: fragments below a lineage's track volume fly as bundles
    double track_volume      # m^3, fragments at least this big fly one by one, ...
    int64_t fragment_budget  # ... and at least V / K for a block of volume V (0: no budget)
    double inv_log_ratio     # 1 / ln(bundle_ratio): bundles are volume bins of that ratio
    int64_t particle_budget  # B: bundles standing for less than the quantum play a roulette
    double quantum           # m^3, the release's volume / B: the real volume a bundle carries
    int64_t dust_budget      # B_d: the same for bundles of harmless fragments (< track_volume)
    double dust_quantum      # m^3, the release's volume / B_d
    int64_t harm_split       # a bin of harmful fragments (>= track_volume) flies this many
    double block_sigma       # -, log-sd of the per-block latent factor (0: off, factor 1)
    int rest_stop            # 1: below stop_speed only where tan(slope) <= mu_r (docs/adr/0021)


cdef struct Block:
    double x, y, z           # m
    double vx, vy, vz        # m/s
    double wx, wy, wz        # rad/s
    double volume            # m^3
    double radius            # m, equivalent sphere (3V/4pi)^(1/3)
    double t                 # s since release
    double rx, ry            # m, release point (runout is measured from it)
    int64_t impacts          # impacts so far in this lineage
    int32_t fragment         # index within the release (creation order)
    int32_t parent           # -1 for a released block
    int16_t generation       # 0 for a released block (DEPOSIT_DTYPE keeps an int16 too)
    uint16_t world           # its clone world in the release (0: the root; _splitting.pxi)
    # 32 bits, in the padding before ``key``: the record keeps its size
    float factor             # -, latent factor of the lineage: mu_r * it, E_t0.5 / it (1: off)
    uint64_t key             # its random stream: (seed, key); children hash (key, index)
    double weight            # real fragments this particle stands for (1: flown one by one)
    double track             # m^3, the lineage's track volume (bounded tracking)


# Output records: 8-byte fields only, so the numpy view needs no padding rules.
# ``weight``: the number of real fragments the record stands for (1 in the full simulation).
cdef struct DepositRec:
    double x, y, z, volume, runout, weight
    int64_t release, fragment, parent, generation, status

cdef struct CrossingRec:
    double volume, radius, energy, height, vx, vy, vz, chainage, time, weight
    int64_t line, release, fragment

cdef struct FenceRec:
    double energy, height, weight
    int64_t fence, release, fragment, outcome


# Release-level splitting (docs/adr/0018): one record per clone world of a release.
cdef struct WorldRec:
    double weight            # -, factor^-depth: the world's share of its release
    double max_importance    # m, largest importance of a rebound of the world's own fragments
    double vref              # m/s, the cloned flight's settle reference speed (resume)
    int64_t release, world   # global release index, world index within it (0: the root)
    int64_t parent           # parent world (-1 for the root)
    int64_t depth            # splits above it = levels used
    int64_t fragment         # the fragment cloned into it (-1 for the root)
    int64_t hops             # the cloned flight's consecutive small hops (resume)
    int64_t split            # 1: it was split (its fragments still pending are shared)
    int64_t resumed          # 1: its clone has resumed its flight


cdef struct Buf:
    char* data
    size_t n                 # records used
    size_t cap               # records allocated
    size_t rec               # bytes per record


cdef struct Rng:
    uint64_t s0, s1, s2, s3  # xoshiro256** state


cdef struct SplitC:
    # Release-level splitting toward target control lines (docs/adr/0018); on = 0: off.
    int on                   # 1: levels given (worlds recorded, even with factor 1)
    int64_t factor           # m, clones per split (a power of two: dyadic weights)
    int64_t nlevels
    const double* levels     # (nlevels,) m, increasing importance levels (energy-line margins)
    double tan_angle         # -, tan of the energy-line angle of the importance function
    const int64_t* target    # (nlines,) 1 for a control line the importance function targets
    double inv_factor        # 1 / factor
    double wcur              # the weight of the world of the fragment in flight (1: off)
    size_t base              # index in ``worlds`` of the current release's root world
    int64_t next_world       # next world index of the current release
    Buf worlds               # WorldRec
    Buf deposit_world        # int64 per deposit record: its world
    Buf crossing_world       # int64 per crossing record
    Buf fence_world          # int64 per fence event
