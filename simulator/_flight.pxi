# --------------------------------------------------------------------------------------------
# Flight: an impact (rolling, rebound, fragmentation, the stopping rules), one fragment's
# flight from start to deposit or break, and one release's blocks and fragments, depth first.
# --------------------------------------------------------------------------------------------
cdef int push_deposit(Ctx* c, const Block* b, int64_t release, int status) noexcept nogil:
    """Record where ``b`` ended, with ``status`` (ST_*) and its runout (m, in plan from its
    release point). Returns RC_*."""
    cdef DepositRec* d = <DepositRec*> buf_push(&c.deposits)
    if d == NULL:
        return RC_NOMEM
    d.x = b.x
    d.y = b.y
    d.z = b.z
    d.volume = b.volume
    d.runout = sqrt((b.x - b.rx) * (b.x - b.rx) + (b.y - b.ry) * (b.y - b.ry))
    d.release = release
    d.fragment = b.fragment
    d.parent = b.parent
    d.generation = b.generation
    d.status = status
    d.weight = b.weight
    return split_tag(c, &c.split.deposit_world, b.world)


cdef inline int can_rest(const double* nrm, double mu) noexcept nogil:
    """1 when a block whose rolling resistance is ``mu`` (-, ``mu_r`` of
    :func:`rolling_factor`: ``tan(phi_r)``) can rest on ground of true unit normal ``nrm``
    (IN, 3): ``tan(beta) <= mu`` with ``cos(beta) = n_z``, that is
    ``sqrt(n_x^2 + n_y^2) <= mu n_z`` (no division). ADR 0006: on a plane of slope beta a
    rolling block decelerates where ``tan(beta) < mu_r`` and accelerates where it is steeper;
    at rest, the resisting couple ``mu_r m g cos(beta) R`` holds the downslope pull
    ``m g sin(beta)`` exactly up to that angle (docs/adr/0021)."""
    return sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1]) <= mu * nrm[2]


cdef inline int may_stop(const Ctx* c, const Block* b, const MaterialC* m, const double* nrm,
                         double* mu) noexcept nogil:
    """1 when the stopping rules may stop ``b`` on material ``m`` where the true ground
    normal is ``nrm`` (IN, 3): always (today's rules, ``mu`` OUT 0) unless
    ``params.rest_stop`` (docs/adr/0021) on a material with rolling resistance; then only
    where it can rest (:func:`can_rest`) with its rolling coefficient ``mu`` (OUT, -)
    ``= rolling_friction * factor + rolling_roughness / R``, the one of
    :func:`rolling_factor` (a material without rolling resistance has no rest angle: there
    the rules are today's). A rolling-friction stop (the friction used up the energy) where
    it cannot rest leaves it at rest for an instant: it goes on."""
    mu[0] = 0.0
    if not c.params.rest_stop or not (m.rolling_friction > 0.0):
        return 1
    mu[0] = m.rolling_friction * b.factor + m.rolling_roughness / b.radius
    return can_rest(nrm, mu[0])


cdef inline void roll_on(Block* b, Flight* f, const double* nrm, double mu,
                         const ParamsC* p) noexcept nogil:
    """Start ``b`` rolling down ground of true unit normal ``nrm`` (IN, 3) steeper than its
    rest angle (``tan(beta) > mu``, -), after an impact that left it slower than
    ``stop_speed`` (docs/adr/0021): add the speed it gains rolling down the plane over one
    base step, ``a dt`` with ``a = g (sin(beta) - mu cos(beta)) / (1 + 2/5)`` (m/s^2, a
    sphere, I = 2/5 m R^2, rolling against the resistance ``mu m g cos(beta)``), along the
    steepest descent ``s = (n_x n_z, n_y n_z, n_z^2 - 1) / sin(beta)``, and set its spin to
    rolling, ``w = n x v / R`` (rad/s). Impacts come every step at such speeds, so this is
    the rolling motion the hop loop cannot start by itself: a block at rest stays in contact
    where it is, step after step."""
    cdef double sb = sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1])
    cdef double a, dv
    if not (sb > 0.0):
        return
    a = p.gravity * (sb - mu * nrm[2]) / 1.4
    if not (a > 0.0):
        return
    dv = a * p.dt / sb
    b.vx += dv * nrm[0] * nrm[2]
    b.vy += dv * nrm[1] * nrm[2]
    b.vz += dv * (nrm[2] * nrm[2] - 1.0)
    b.wx = (nrm[1] * b.vz - nrm[2] * b.vy) / b.radius
    b.wy = (nrm[2] * b.vx - nrm[0] * b.vz) / b.radius
    b.wz = (nrm[0] * b.vy - nrm[1] * b.vx) / b.radius
    f.erot = 0.2 * f.mass * b.radius * b.radius * (b.wx * b.wx + b.wy * b.wy + b.wz * b.wz)


cdef inline void settle_check(const Ctx* c, Block* b, Flight* f, const double* v,
                              const double* nrm, double sp, int stop_ok,
                              double rest_mu) noexcept nogil:
    """The stopping rules after a rebound of speed ``sp`` (m/s): below ``stop_speed``; or
    ``settle_hops`` consecutive small hops (apex below ``settle_height`` m along the normal
    ``nrm``) none faster than the first of them. Sets ``f.status = ST_STOPPED``.

    ``stop_ok`` 0 (:func:`may_stop`: under the rest rule of docs/adr/0021, on ground steeper
    than the block's rest angle, ``rest_mu`` its rolling coefficient): the speed rule does
    not stop it (:func:`roll_on` starts it down the slope instead; ``v`` is the velocity
    before that), and while it moves up the slope (``v . (n_x, n_y) < 0``: it slows
    down under gravity and comes back) the small hops are counted afresh; moving down the
    slope, hops that do not speed up mean the contacts' losses hold it: the small-hop rule
    stops it as today."""
    cdef double vnt, apex
    if not stop_ok and sp < c.params.stop_speed:
        roll_on(b, f, nrm, rest_mu, &c.params)      # below stop_speed where it cannot rest
    if not stop_ok:
        if v[0] * nrm[0] + v[1] * nrm[1] < 0.0:
            f.small_hops = 0
            return
    elif sp < c.params.stop_speed:
        f.status = ST_STOPPED
        return
    vnt = v[0] * nrm[0] + v[1] * nrm[1] + v[2] * nrm[2]
    apex = vnt * vnt / (2.0 * c.params.gravity)
    if apex < c.params.settle_height:
        if f.small_hops == 0:
            f.v_ref = sp
        f.small_hops += 1
        if f.small_hops >= c.params.settle_hops:
            if sp <= f.v_ref:
                f.status = ST_STOPPED
                return
            f.small_hops = 0
    else:
        f.small_hops = 0


cdef inline double impact_rebound(Ctx* c, const Block* b, const MaterialC* m, double* v,
                                  double* w, const double* nrm, int flight) noexcept nogil:
    """The rebound of the impact of ``b`` with velocity ``v`` and spin ``w`` (IN/OUT) on the
    ground of true normal ``nrm`` (IN) and material ``m``; ``flight``: the hop that ends here
    rose above ``rolling_hop``. Two draws of the flight stream for the roughness tilt, E_t0.5
    over the block's latent factor, after a flight the obstacle met (when ``m`` has obstacle
    heights), the off-centre impact (lever ``m.eccentricity``, or for a block that carries
    its own lever scale ``c.lever`` > 0, ``c.lever * m.lever_share``: docs/adr/0020, 0021)
    and the lateral deviation (when ``m.deviation`` > 0). Returns v_N^r (m/s).

    The obstacle's and the deviation's draws are hashed from (``b.key``, impact count): they
    spend none of the flight stream, so with those laws off (obstacle heights and
    ``deviation`` 0) every draw and result is the one of the kernel without them."""
    cdef double u = uni(&c.flight_rng)
    cdef double sk = uni(&c.flight_rng)
    cdef double tilt = 0.0
    cdef double psi = 0.0
    cdef double vnr
    if flight and (m.rg70 > 0.0 or m.rg20 > 0.0 or m.rg10 > 0.0):
        tilt = obstacle_tilt(obstacle_height(
            m, hash_uniform(b.key ^ RR_OBSTACLE_SALT, b.impacts)), b.radius)
        psi = obstacle_azimuth(v, nrm, tilt, b.key ^ RR_AZIMUTH_SALT, b.impacts)
    cdef double vni = 0.0
    cdef double e_in = 0.0
    cdef double ecc = m.eccentricity
    if c.lever > 0.0:
        ecc = c.lever * m.lever_share         # the block's own lever scale (docs/adr/0021)
    if flight and ecc > 0.0:
        vni = -(v[0] * nrm[0] + v[1] * nrm[1] + v[2] * nrm[2])
        e_in = 0.5 * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + 0.2 * b.radius * b.radius * (
            w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    vnr = rebound(v, w, nrm, b.radius, b.volume, m, u, sk, m.et05 / b.factor, tilt, psi, NULL)
    if flight and ecc > 0.0 and vni > 0.0:
        eccentric(v, w, nrm, b.radius, vni, vnr, ecc * (
            2.0 * hash_uniform(b.key ^ RR_ECCENTRIC_SALT, b.impacts) - 1.0), e_in)
    if flight and m.deviation > 0.0:
        deviate(v, w, nrm, m.deviation * (
            2.0 * hash_uniform(b.key ^ RR_DEVIATION_SALT, b.impacts) - 1.0))
    return vnr


cdef inline int impact(Ctx* c, Block* b, Flight* f, int32_t* next_id) noexcept nogil:
    """The block is on the ground: rolling resistance over the hop that ends here, rebound
    off the cell's material (after a flight, with the obstacle it meets when the material has
    obstacle heights), the lateral deviation after a flight, fragmentation, the stopping
    rules. A flight is a hop whose apex rose above ``rolling_hop`` (the rolling regime's test,
    :func:`rolling_factor`): obstacles and deviations are events of a rebound, met once per
    flight; in the rolling regime the contacts come every step, and the size-dependent loss
    there is the rolling roughness, per metre rolled (resolution-free). Sets
    ``f.status`` when the fragment ends (stopped, limit) or broke (its fragments pushed).

    The block's latent factor ``b.factor`` multiplies the rolling coefficient (and divides
    E_t0.5, :func:`impact_rebound`). Returns RC_*."""
    cdef const ParamsC* p = &c.params
    cdef const Grid* g = &c.grid
    cdef const MaterialC* m
    cdef double nrm[3]
    cdef double v[3]
    cdef double w[3]
    cdef LawTrace trace
    cdef double rf, vnr, sp, vni, rest_mu
    cdef int64_t cell, k
    cdef int rc, flight, stop_ok
    c.counters.impacts += 1
    b.impacts += 1
    if b.impacts > p.max_impacts:
        f.status = ST_LIMIT
        return RC_OK
    ground_zn(g, b.x, b.y, nrm)
    cell = f.cell
    m = c.materials
    if g.mat != NULL and cell >= 0:
        m = c.materials + g.mat[cell]
    v[0] = b.vx
    v[1] = b.vy
    v[2] = b.vz
    w[0] = b.wx
    w[1] = b.wy
    w[2] = b.wz
    stop_ok = may_stop(c, b, m, nrm, &rest_mu)
    # the hop that ends here was a flight (apex above rolling_hop), not the rolling regime
    vni = v[0] * nrm[0] + v[1] * nrm[1] + v[2] * nrm[2]
    flight = vni * vni > 2.0 * p.gravity * nrm[2] * m.rolling_hop
    # rolling resistance: the work over the hop that ends here, off the incoming state
    if m.rolling_friction > 0.0:
        rf = rolling_factor(v, w, nrm, b.radius, sqrt(
            (b.x - f.px) * (b.x - f.px) + (b.y - f.py) * (b.y - f.py) +
            (b.z - f.pz) * (b.z - f.pz)), m, p.gravity, b.factor)
        if rf == 0.0 and stop_ok:
            c.counters.rolling_stops += 1
            f.status = ST_STOPPED            # the rolling friction used up the kinetic energy
            return RC_OK
        if rf < 1.0:
            for k in range(3):
                v[k] *= rf
                w[k] *= rf
    f.px = b.x                               # every impact (materials may change on the way)
    f.py = b.y
    f.pz = b.z
    vnr = impact_rebound(c, b, m, v, w, nrm, flight)
    b.vx = v[0]
    b.vy = v[1]
    b.vz = v[2]
    b.wx = w[0]
    b.wy = w[1]
    b.wz = w[2]
    f.erot = 0.2 * f.mass * b.radius * b.radius * (b.wx * b.wx + b.wy * b.wy + b.wz * b.wz)
    sp = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if p.fragmentation:
        if not (f.ia >= 0.0):
            f.ia = impact_area(b.volume)     # once per fragment, at its first impact
        rc = LAWS[m.law](b.volume, f.ia, 0.5 * f.mass * vnr * vnr, m, p.min_fragment_volume,
                         &trace, &c.fragment_volumes)
        if rc != RC_OK:
            return rc
        if c.fragment_volumes.n >= 2:
            c.counters.breaks += 1
            f.status = ST_BROKEN
            return break_up(c, b, m, v, sp, nrm, next_id)
    settle_check(c, b, f, v, nrm, sp, stop_ok, rest_mu)
    return split_check(c, b, f) if c.split.on else RC_OK     # splitting (_splitting.pxi)


cdef inline int flight_start(Ctx* c, Block* b, int64_t release, Flight* f) noexcept nogil:
    """Start the flight ``f`` (OUT) of the block ``b`` of global release ``release``: seed its
    stream, count it, find its cell and height, record its first trajectory point (when kept)
    and its first cell. A block over no ground gets ``f.status = ST_EXITED``; one below the
    ground is lifted onto it. Returns RC_*."""
    cdef const Grid* g = &c.grid
    cdef int64_t cell
    cdef int64_t* ti
    cdef int resume
    rr_seed(&c.flight_rng.s0, c.seed, b.key)       # fly never nests: one stream in the context
    f.release = release
    f.mark = release + 1
    f.keep = release < c.keep_upto and (c.keep_fragments <= 0 or b.fragment < c.keep_fragments)
    f.px = b.x
    f.py = b.y
    f.pz = b.z
    f.skip_eps = 0.0
    f.v_ref = 0.0
    f.small_hops = 0
    f.fence_line = -1
    f.status = -1
    f.mass = c.params.density * b.volume
    f.ia = -1.0
    f.erot = 0.2 * f.mass * b.radius * b.radius * (b.wx * b.wx + b.wy * b.wy + b.wz * b.wz)
    resume = split_flight_start(c, b, f)     # a clone resuming its parent's flight: 1
    c.counters.fragments += 1
    if not resume:
        c.counters.represented += b.weight
    f.h0 = b.z - ground_z(g, b.x, b.y)
    cell = locate(g, f, b.x, b.y)
    if f.keep:
        ti = <int64_t*> buf_push(&c.traj_index)
        if ti == NULL:
            return RC_NOMEM
        ti[0] = release
        ti[1] = b.fragment
        ti[2] = <int64_t> c.traj_points.n
        if push_tpt(c, b.x, b.y, b.z) != RC_OK:
            return RC_NOMEM
    if not (f.h0 == f.h0) or cell < 0 or isnan(g.z[cell]):
        f.status = ST_EXITED
    elif not resume:
        if f.h0 < 0.0:
            b.z -= f.h0
            f.h0 = 0.0
        cell_visit(c, b, cell, f.mark,
                   0.5 * f.mass * (b.vx * b.vx + b.vy * b.vy + b.vz * b.vz) + f.erot, f.h0)
    return RC_OK


cdef int fly(Ctx* c, Block* b, int64_t release, int32_t* next_id) noexcept nogil:
    """Simulate one fragment until it ends (deposit row) or breaks (children pushed).

    :func:`flight_start`, then a loop of steps: :func:`step_length`, :func:`contact_search`,
    :func:`fence_search`, :func:`step_advance` (rasters, control lines, the move), then a
    fence event or an :func:`impact` (rolling, rebound, :func:`break_up`,
    :func:`settle_check`).

    Its random draws (rebound roughness, its children's cone directions) come from its own
    stream, keyed by (seed, ``b.key``); a child's key hashes its parent's key and its index.
    So a change of one fragment's fate (say one child more) leaves every other fragment's
    draws as they were: common random numbers across parameter sets and scenarios.
    Returns RC_*."""
    cdef const ParamsC* p = &c.params
    cdef const Grid* g = &c.grid
    cdef Flight f
    cdef Step s
    cdef int rc
    cdef double zg
    rc = flight_start(c, b, release, &f)
    if rc != RC_OK:
        return rc
    while f.status < 0:
        if b.t >= p.max_time:
            f.status = ST_LIMIT
            break
        s.tau = step_length(c, b, &f, f.h0)
        c.counters.steps += 1
        contact_search(c, b, &s, f.h0)
        fence_search(c, b, &s, &f)
        rc = step_advance(c, b, &f, &s)
        if rc != RC_OK:
            return rc
        if f.status >= 0:
            break
        if s.fence_hit:
            rc = fence_event(c, b, release, f.fence_line, f.mass, &f.erot, f.h0, &f.status)
            if rc != RC_OK:
                return rc
            zg = ground_z(g, b.x, b.y)
            if f.status < 0 and zg != zg:
                # A fence standing within half a cell of nodata: the block that passes it
                # is over undefined ground (bilinear terrain), so it has left the terrain.
                f.status = ST_EXITED
                break
            f.skip_eps = 1e-9
            continue
        if s.contact:
            rc = impact(c, b, &f, next_id)
            if rc != RC_OK:
                return rc
    if f.status != ST_BROKEN and f.status != ST_SPLIT:
        if f.status == ST_STOPPED or f.status == ST_FENCE:
            b.vx = 0.0
            b.vy = 0.0
            b.vz = 0.0
        return push_deposit(c, b, release, f.status)
    return RC_OK


cdef inline void released_block(const Ctx* c, Rng* rng, const double* source, int64_t release,
                                int64_t k, int32_t fragment, Block* blk) noexcept nogil:
    """Block ``k`` (OUT ``blk``) of release ``release`` from its source point ``source`` (IN,
    2, m): 8 draws of the release's stream ``rng`` (always consumed, in this order) perturb
    its start point (uniform in the ``jitter`` disc), velocity and spin. Its height is NaN
    over no ground."""
    cdef double r, phi
    r = c.jitter * sqrt(uni(rng))
    phi = 2.0 * M_PI * uni(rng)
    memset(blk, 0, sizeof(Block))
    blk.x = source[0] + r * cos(phi)
    blk.y = source[1] + r * sin(phi)
    blk.vx = c.velocity[0] + c.speed_jitter * (2.0 * uni(rng) - 1.0)
    blk.vy = c.velocity[1] + c.speed_jitter * (2.0 * uni(rng) - 1.0)
    blk.vz = c.velocity[2] + c.speed_jitter * (2.0 * uni(rng) - 1.0)
    blk.wx = c.spin[0] + c.spin_jitter * (2.0 * uni(rng) - 1.0)
    blk.wy = c.spin[1] + c.spin_jitter * (2.0 * uni(rng) - 1.0)
    blk.wz = c.spin[2] + c.spin_jitter * (2.0 * uni(rng) - 1.0)
    blk.z = ground_z(&c.grid, blk.x, blk.y) + c.release_height
    blk.volume = c.volumes[k]
    blk.radius = pow(0.75 * blk.volume / M_PI, 1.0 / 3.0)
    blk.rx = blk.x
    blk.ry = blk.y
    blk.fragment = fragment
    blk.parent = -1
    blk.generation = 0
    blk.key = rr_child_key(~(<uint64_t> release), <uint64_t> k)
    blk.weight = 1
    blk.track = 0.0
    blk.factor = latent_factor(blk.key, c.params.block_sigma)   # fragments inherit it
    if c.params.bounded:
        # fragment_budget 0: no budget, every fragment of at least track_volume flies alone
        if c.params.fragment_budget > 0:
            blk.track = blk.volume / <double> c.params.fragment_budget
        if blk.track < c.params.track_volume:
            blk.track = c.params.track_volume


cdef int run_release(Ctx* c, int64_t release) noexcept nogil:
    """All blocks of one release (an IBSD) and their fragments, depth first. The release's
    stream (seed, release) draws the released blocks' perturbations (:func:`released_block`);
    every block and fragment then flies on its own stream (see ``fly``)."""
    cdef Rng rng
    cdef Block blk
    cdef Block* top
    cdef int64_t k
    cdef int rc
    cdef int32_t next_id = 0
    cdef const double* source
    rr_seed(&rng.s0, c.seed, <uint64_t> release)
    c.stack.n = 0
    rc = split_release_start(c, release)
    if rc != RC_OK:
        return rc
    source = c.sources + 2 * (release % c.n_sources)
    for k in range(c.n_volumes):
        released_block(c, &rng, source, release, k, next_id, &blk)
        next_id += 1
        # block k's lever scale, for its fragments too: they fly before block k + 1
        c.lever = c.levers[k] if c.levers != NULL else 0.0
        if isnan(blk.z):
            # released over nodata / outside: an exited block (counted, not simulated)
            blk.z = 0.0
            c.counters.fragments += 1
            rc = push_deposit(c, &blk, release, ST_EXITED)
            if rc != RC_OK:
                return rc
            continue
        rc = fly(c, &blk, release, &next_id)
        if rc != RC_OK:
            return rc
        while c.stack.n > 0:
            top = (<Block*> c.stack.data) + (c.stack.n - 1)
            blk = top[0]
            c.stack.n -= 1
            rc = fly(c, &blk, release, &next_id)
            if rc != RC_OK:
                return rc
    return RC_OK
