# --------------------------------------------------------------------------------------------
# Test hooks: Python-callable wrappers of single pieces of the kernel, for the tests and the
# comparison with the pure-Python reference. ``Engine`` never calls them.
# --------------------------------------------------------------------------------------------
def _rebound(double[::1] v, double[::1] w, double[::1] n, double R, double V, dict mat,
             double u_slope, double u_aspect, double factor=1.0, double tilt=0.0,
             double psi=0.0):
    """Test hook: one rebound with explicit draws (``factor``: the block's latent factor,
    ``tilt`` and ``psi`` rad: the obstacle's tilt and azimuth); returns
    (v, w, vNr, kn, kt, theta, capped)."""
    cdef MaterialC m = material_from_dict(mat)
    cdef double vv[3]
    cdef double ww[3]
    cdef double nn[3]
    cdef ReboundTrace trace
    cdef int k
    for k in range(3):
        vv[k] = v[k]
        ww[k] = w[k]
        nn[k] = n[k]
    vnr = rebound(vv, ww, nn, R, V, &m, u_slope, u_aspect, m.et05 / factor, tilt, psi,
                  &trace)
    return ((vv[0], vv[1], vv[2]), (ww[0], ww[1], ww[2]), vnr, trace.kn, trace.kt, trace.theta,
            bool(trace.capped))


def _rolling_factor(double[::1] v, double[::1] w, double[::1] n, double R, double dist,
                    dict mat, double g=9.81, double factor=1.0):
    """Test hook: the rolling-resistance factor of one impact (see ``rolling_factor``;
    ``factor`` the block's latent factor)."""
    cdef MaterialC m = material_from_dict(mat)
    cdef double vv[3]
    cdef double ww[3]
    cdef double nn[3]
    cdef int k
    for k in range(3):
        vv[k] = v[k]
        ww[k] = w[k]
        nn[k] = n[k]
    return rolling_factor(vv, ww, nn, R, dist, &m, g, factor)


def _fragment_volumes(double V, double ekn, dict mat, double v_min):
    """Test hook: the fragment volumes (m3) of one impact by the material's law, and
    (r, b, q, N_a, I_a, L_max, D_f)."""
    cdef MaterialC m = material_from_dict(mat)
    cdef Buf out
    cdef LawTrace trace
    cdef int rc
    memset(&trace, 0, sizeof(LawTrace))
    if m.law < 0 or m.law > 1:
        raise ValueError("unknown fragmentation law")
    if buf_init(&out, sizeof(double), 64) != RC_OK:
        raise MemoryError
    try:
        rc = LAWS[m.law](V, impact_area(V), ekn, &m, v_min, &trace, &out)
        if rc != RC_OK:
            raise MemoryError
        vols = np.empty(out.n, dtype=np.float64)
        if out.n:
            memcpy(cnp.PyArray_DATA(vols), out.data, out.n * sizeof(double))
    finally:
        buf_free(&out)
    return vols, (trace.area_ratio, trace.b, trace.q, trace.new_area, trace.impact_area,
                  trace.l_max, trace.d_f)


def _cone_directions(double[::1] axis, double aperture_deg, double[:, ::1] u):
    """Test hook: directions (n, 3) from draws u (n, 2) in the cone around ``axis``."""
    cdef Py_ssize_t i
    cdef double a[3]
    cdef double d[3]
    cdef double ch = cos(0.5 * aperture_deg * M_PI / 180.0)
    a[0] = axis[0]
    a[1] = axis[1]
    a[2] = axis[2]
    normalize(a)
    out = np.empty((u.shape[0], 3))
    cdef double[:, ::1] o = out
    for i in range(u.shape[0]):
        cone_dir(a, ch, u[i, 0], u[i, 1], d)
        o[i, 0] = d[0]
        o[i, 1] = d[1]
        o[i, 2] = d[2]
    return out


def _uniforms(uint64_t seed, uint64_t release, Py_ssize_t n):
    """Test hook: the first n U[0,1) draws of the stream keyed by (seed, release)."""
    cdef Rng r
    cdef Py_ssize_t i
    rr_seed(&r.s0, seed, release)
    out = np.empty(n)
    cdef double[::1] o = out
    for i in range(n):
        o[i] = uni(&r)
    return out


def _ground(const double[:, ::1] z, double x0, double y0, double cs, double[:, ::1] xy):
    """Test hook: (n, 4) array of ground height and normal at points xy (n, 2)."""
    cdef Grid g
    cdef Py_ssize_t i
    cdef double nn[3]
    g.z = &z[0, 0]
    g.mat = NULL
    g.ny = z.shape[0]
    g.nx = z.shape[1]
    g.x0 = x0
    g.y0 = y0
    g.cs = cs
    g.inv_cs = 1.0 / cs
    out = np.empty((xy.shape[0], 4))
    cdef double[:, ::1] o = out
    for i in range(xy.shape[0]):
        o[i, 0] = ground_zn(&g, xy[i, 0], xy[i, 1], nn)
        o[i, 1] = nn[0]
        o[i, 2] = nn[1]
        o[i, 3] = nn[2]
    return out


def _bundles(double[::1] volumes, double track, double weight=1.0, double quantum=0.0,
             double bundle_ratio=4.0, uint64_t key=0, double track_volume=INFINITY,
             int64_t harm_split=1, double dust_quantum=-1.0):
    """Test hook: which fragments of one break fly in bounded tracking, for a parent of weight
    ``weight`` whose lineage's track volume is ``track`` (m3), in a release of volume quantum
    ``quantum`` (m3) for harmful bundles and ``dust_quantum`` (m3; negative: ``quantum``) for
    harmless ones: (indices, weights)."""
    cdef ParamsC p
    cdef Block b
    cdef BundlePlan plan
    cdef Py_ssize_t k
    cdef double wk
    memset(&p, 0, sizeof(ParamsC))
    memset(&b, 0, sizeof(Block))
    p.bounded = 1
    p.inv_log_ratio = 1.0 / log(bundle_ratio)
    p.quantum = quantum
    p.dust_quantum = quantum if dust_quantum < 0.0 else dust_quantum
    p.track_volume = track_volume
    p.harm_split = harm_split
    b.weight = weight
    b.track = track
    b.key = key
    bundle_plan(&p, &b, &volumes[0], volumes.shape[0], &plan)
    idx, wts = [], []
    for k in range(volumes.shape[0]):
        wk = bundle_take(&p, &b, &plan, k, volumes[k])
        if wk != 0.0:
            idx.append(k)
            wts.append(wk)
    return np.asarray(idx, dtype=np.int64), np.asarray(wts, dtype=np.float64)


def _latent_factors(uint64_t seed, int64_t release, int64_t n_volumes, double sigma):
    """Test hook: the latent factors (-) of the ``n_volumes`` released blocks of release
    ``release`` (their keys as ``released_block`` makes them; the seed keys only the
    streams, not the factor), in the 32 bits a block keeps."""
    return [<double> (<float> latent_factor(rr_child_key(~(<uint64_t> release), <uint64_t> k),
                                            sigma))
            for k in range(n_volumes)]


def _obstacle(dict mat, double R, double u):
    """Test hook: (obstacle height m, contact-plane tilt rad) met by a sphere of radius ``R``
    (m) for the draw ``u`` in [0, 1)."""
    cdef MaterialC m = material_from_dict(mat)
    cdef double h = obstacle_height(&m, u)
    return h, obstacle_tilt(h, R)


def _obstacle_azimuths(double[::1] v, double[::1] n, double tilt, uint64_t key, int64_t count):
    """Test hook: the obstacle azimuths (rad) of ``count`` impacts (j = 0 .. count-1) of a
    block of velocity ``v`` (m/s) on ground of normal ``n``, faces tilted by ``tilt`` (rad)."""
    cdef double vv[3]
    cdef double nn[3]
    cdef int k
    for k in range(3):
        vv[k] = v[k]
        nn[k] = n[k]
    return [obstacle_azimuth(vv, nn, tilt, key, j) for j in range(count)]


def _break_children(double[::1] volumes, double factor, uint64_t key, dict mat):
    """Test hook: break a block of latent factor ``factor`` and key ``key`` into fragments of
    ``volumes`` (m3, full tracking); returns [(key, factor)] of the fragments pushed."""
    cdef Ctx c
    cdef Block b
    cdef MaterialC m = material_from_dict(mat)
    cdef double v[3]
    cdef double nrm[3]
    cdef int32_t next_id = 1
    cdef int64_t k
    cdef Block* ch
    memset(&c, 0, sizeof(Ctx))
    memset(&b, 0, sizeof(Block))
    if buf_init(&c.stack, sizeof(Block), 16) or buf_init(&c.fragment_volumes, sizeof(double), 16):
        raise MemoryError
    try:
        for k in range(volumes.shape[0]):
            (<double*> buf_push(&c.fragment_volumes))[0] = volumes[k]
        rr_seed(&c.flight_rng.s0, 1, key)
        b.volume = 1.0
        b.radius = 0.62
        b.key = key
        b.weight = 1.0
        b.factor = factor
        v[:] = [3.0, 0.0, 1.0]
        nrm[:] = [0.0, 0.0, 1.0]
        if break_up(&c, &b, &m, v, sqrt(10.0), nrm, &next_id) != RC_OK:
            raise MemoryError
        ch = <Block*> c.stack.data
        return [(ch[k].key, ch[k].factor) for k in range(<int64_t> c.stack.n)]
    finally:
        buf_free(&c.stack)
        buf_free(&c.fragment_volumes)


def _eccentric(double[::1] v, double[::1] w, double[::1] n, double R, double vni, double vnr,
               double lever, double e_in):
    """Test hook: the off-centre impact after a rebound (see ``eccentric``); returns (v, w)."""
    cdef double vv[3]
    cdef double ww[3]
    cdef double nn[3]
    cdef int k
    for k in range(3):
        vv[k] = v[k]
        ww[k] = w[k]
        nn[k] = n[k]
    eccentric(vv, ww, nn, R, vni, vnr, lever, e_in)
    return (vv[0], vv[1], vv[2]), (ww[0], ww[1], ww[2])


def _can_rest(double[::1] n, double mu):
    """Test hook: 1 when a block of rolling coefficient ``mu`` (-) can rest on ground of unit
    normal ``n`` (tan(slope) <= mu, docs/adr/0021), else 0."""
    cdef double nn[3]
    cdef int k
    for k in range(3):
        nn[k] = n[k]
    return can_rest(nn, mu)


def _roll_on(double[::1] v, double[::1] n, double R, double mu, double g, double dt):
    """Test hook: ((vx, vy, vz) m/s, (wx, wy, wz) rad/s) of a block of velocity ``v`` and
    radius ``R`` (m) after :func:`roll_on` on ground of unit normal ``n``, rolling
    coefficient ``mu`` (-), gravity ``g`` (m/s^2) and base step ``dt`` (s)."""
    cdef Block b
    cdef Flight f
    cdef ParamsC p
    cdef double nn[3]
    cdef int k
    memset(&b, 0, sizeof(Block))
    memset(&f, 0, sizeof(Flight))
    memset(&p, 0, sizeof(ParamsC))
    for k in range(3):
        nn[k] = n[k]
    b.vx = v[0]
    b.vy = v[1]
    b.vz = v[2]
    b.radius = R
    p.gravity = g
    p.dt = dt
    roll_on(&b, &f, nn, mu, &p)
    return (b.vx, b.vy, b.vz), (b.wx, b.wy, b.wz)
