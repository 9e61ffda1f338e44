# --------------------------------------------------------------------------------------------
# The engine: the Python edge of the kernel. Inputs (validated by simulator.simulate) become C
# structs once; outputs become numpy arrays once; ``Engine.run`` runs releases under nogil.
# --------------------------------------------------------------------------------------------
DEPOSIT_RAW = np.dtype([("x", "f8"), ("y", "f8"), ("z", "f8"), ("volume", "f8"),
                        ("runout", "f8"), ("weight", "f8"), ("release", "i8"), ("fragment", "i8"),
                        ("parent", "i8"), ("generation", "i8"), ("status", "i8")])
CROSSING_RAW = np.dtype([("volume", "f8"), ("radius", "f8"), ("energy", "f8"), ("height", "f8"),
                         ("vx", "f8"), ("vy", "f8"), ("vz", "f8"), ("chainage", "f8"),
                         ("time", "f8"), ("weight", "f8"), ("line", "i8"), ("release", "i8"),
                         ("fragment", "i8")])
WORLD_RAW = np.dtype([("weight", "f8"), ("max_importance", "f8"), ("vref", "f8"),
                      ("release", "i8"), ("world", "i8"), ("parent", "i8"), ("depth", "i8"),
                      ("fragment", "i8"), ("hops", "i8"), ("split", "i8"), ("resumed", "i8")])
FENCE_RAW = np.dtype([("energy", "f8"), ("height", "f8"), ("weight", "f8"), ("fence", "i8"),
                      ("release", "i8"), ("fragment", "i8"), ("outcome", "i8")])


cdef object buf_to_array(Buf* b, object dtype):
    """Copy a buffer's records into a new array of ``dtype`` (itemsize == record size)."""
    out = np.empty(b.n * b.rec, dtype=np.uint8).view(dtype)
    if b.n:
        memcpy(cnp.PyArray_DATA(out), b.data, b.n * b.rec)
    return out


cdef MaterialC material_from_dict(dict d) except *:
    """The kernel's material from :meth:`simulator.Material.as_kernel_dict` (degrees and the
    energy loss turned into the cosines, sines and speed factor the hot loop uses)."""
    cdef MaterialC m
    m.kna = d["kna"]
    m.knb = d["knb"]
    m.kn_max = d["kn_max"]
    m.et05 = d["et05"]
    m.kt_size_exponent = d.get("kt_size_exponent", 1.0)
    m.slope_var = d["slope_var"]
    m.aspect_var = d["aspect_var"]
    m.a1 = d["a1"]
    m.a2 = d["a2"]
    m.b1 = d["b1"]
    m.b2 = d["b2"]
    m.q1 = d["q1"]
    m.q2 = d["q2"]
    m.break_ratio = d["break_ratio"]
    m.cos_half_cone = cos(0.5 * d["cone_deg"] * M_PI / 180.0)
    m.sin_limit = sin(d["cone_limit_deg"] * M_PI / 180.0)
    m.speed_keep = sqrt(1.0 - d["energy_loss"])
    m.spin_factor = d["spin_factor"]
    se = d.get("scale_exponent")
    m.scale_exponent = 0.0 if se is None else se
    m.law = LAW_SCALE_INVARIANT if se is None else LAW_SCALE_VARIANT
    m.rolling_friction = d.get("rolling_friction", 0.0)
    m.rolling_hop = d.get("rolling_hop", 0.5)
    m.rolling_roughness = d.get("rolling_roughness", 0.0)
    m.rg70 = d.get("rg70", 0.0)
    m.rg20 = d.get("rg20", 0.0)
    m.rg10 = d.get("rg10", 0.0)
    m.deviation = d.get("deviation", 0.0)
    m.eccentricity = d.get("eccentricity", 0.0)
    m.lever_share = d.get("lever_share", 1.0)
    return m


cdef class Engine:
    """One simulation run's kernel state: terrain, parameters, lines, buffers and rasters.

    Built by :func:`simulator.simulate` from validated inputs; ``run(start, n)`` simulates
    releases ``[start, start + n)`` (appending, in release order) under ``nogil``.

    Parameters (keyword-only)
    ----------
    grid : dict
        ``z`` (ny, nx) float64 elevation, m, row 0 the north edge, NaN nodata;
        ``material_index`` (ny, nx) int32 index into ``materials`` per cell, or None (material
        0 everywhere); ``x0``, ``y0`` (m) the top-left corner; ``cell_size`` (m);
        ``grad_max`` (-) the largest slope of a bilinear patch; ``tiles`` (nty, ntx, 4) float64
        slope bounds per tile (:meth:`simulator.Terrain.slope_tiles`) or None (fixed steps);
        ``tile`` the patches per tile side.
    materials : list of dict
        :meth:`simulator.Material.as_kernel_dict` of each material, index 0 the default.
    params : dict
        :meth:`simulator.SimulationParams.kernel_dict`: one key per ``ParamsC`` field
        (``_types.pxd``), named as the field.
    releases : dict
        :meth:`simulator.Releases.kernel_dict` (points (n, 2) m, volumes (k,) m3, ...).
    lines, fences : dict
        Segment arrays of the control lines and of the active fences (``simulator.core``).
    seed : int
        0 <= seed < 2**64, keys every random stream with the release and fragment.
    keep_upto : int
        Trajectories are recorded for releases below this global index.
    keep_fragments : int
        ... and for their fragments whose id is below it (ids are given in creation order:
        the released block is 0); 0: every fragment.
    split : dict or None
        Release-level splitting (docs/adr/0018, :meth:`simulator.Splitting.kernel_dict`):
        ``factor`` (a power of two), ``levels`` (k,) float64 m increasing, ``tan_angle``, ``target``
        (nlines,) int64 flags; None: off.
    """
    cdef Ctx c
    cdef MaterialC* materials_c
    cdef object _keep            # arrays whose memory the C pointers use
    cdef public object passages, reach_count, max_energy, max_height
    cdef public object energy_histogram, height_histogram

    def __cinit__(self):
        memset(&self.c, 0, sizeof(Ctx))

    def __init__(self, *, dict grid, list materials, dict params, dict releases, dict lines,
                 dict fences, uint64_t seed, int64_t keep_upto, int64_t keep_fragments=0,
                 dict split=None):
        self._keep = []
        self._set_grid(grid)
        self._set_materials(materials)
        self._set_params(params)
        self._set_lines(&self.c.lines, lines)
        self._set_lines(&self.c.fences, fences)
        self._set_releases(releases)
        self.c.seed = seed
        self.c.keep_upto = keep_upto
        self.c.keep_fragments = keep_fragments
        self._set_rasters()
        self._allocate_buffers()
        self.c.split.wcur = 1.0
        if split is not None:
            self._set_split(split)

    cdef _set_split(self, dict split):
        cdef SplitC* s = &self.c.split
        levels = np.ascontiguousarray(split["levels"], dtype=np.float64)
        target = np.ascontiguousarray(split["target"], dtype=np.int64)
        if target.shape[0] != self.c.lines.nlines or levels.shape[0] < 1:
            raise ValueError("split: one target flag per control line and at least one level")
        cdef const double[::1] lv = levels
        cdef const int64_t[::1] tg = target
        self._keep += [levels, target]
        s.levels = &lv[0]
        s.target = &tg[0]
        s.nlevels = lv.shape[0]
        s.factor = split["factor"]
        s.tan_angle = split["tan_angle"]
        s.inv_factor = 1.0 / <double> s.factor
        cdef int rc = 0
        rc |= buf_init(&s.worlds, sizeof(WorldRec), 64)
        rc |= buf_init(&s.deposit_world, sizeof(int64_t), 1024)
        rc |= buf_init(&s.crossing_world, sizeof(int64_t), 256)
        rc |= buf_init(&s.fence_world, sizeof(int64_t), 64)
        if rc != RC_OK:
            raise MemoryError("cannot allocate the splitting buffers")
        s.on = 1

    cdef _set_grid(self, dict grid):
        cdef Grid* g = &self.c.grid
        cdef const double[:, ::1] z = grid["z"]
        cdef const double[:, :, ::1] tiles
        cdef const int32_t[:, ::1] material_index
        cdef int64_t tile = grid["tile"]
        self._keep.append(grid["z"])
        g.z = &z[0, 0]
        g.ny = z.shape[0]
        g.nx = z.shape[1]
        g.x0 = grid["x0"]
        g.y0 = grid["y0"]
        g.cs = grid["cell_size"]
        g.inv_cs = 1.0 / g.cs
        g.grad_max = grid["grad_max"]
        if grid["tiles"] is not None:
            tiles = grid["tiles"]
            self._keep.append(grid["tiles"])
            g.tiles = &tiles[0, 0, 0]
            g.nty = tiles.shape[0]
            g.ntx = tiles.shape[1]
            g.tile = tile
            g.ntx_d = <double> g.ntx
            g.nty_d = <double> g.nty
            g.tile_d = <double> tile
            g.inv_tile = 1.0 / <double> tile
            g.tile_pow2 = tile > 0 and (tile & (tile - 1)) == 0
            g.tile_reach = tile * g.cs
        if grid["material_index"] is not None:
            material_index = grid["material_index"]
            self._keep.append(grid["material_index"])
            g.mat = &material_index[0, 0]

    cdef _set_materials(self, list materials):
        self.materials_c = <MaterialC*> malloc(max(1, len(materials)) * sizeof(MaterialC))
        if self.materials_c == NULL:
            raise MemoryError
        for k, md in enumerate(materials):
            self.materials_c[k] = material_from_dict(md)
        self.c.materials = self.materials_c
        self.c.n_materials = len(materials)

    cdef _set_params(self, dict params):
        # Cython's dict -> struct conversion reads every ParamsC field by its own name (a
        # missing key raises ValueError) but drops a key that is no field: refuse those, so a
        # parameter the kernel does not know cannot pass unnoticed.
        self.c.params = params
        unknown = set(params).difference(self.params())
        if unknown:
            raise ValueError(f"not kernel parameters (ParamsC fields): {sorted(unknown)}")

    cdef _set_lines(self, Lines* L, dict d):
        L.nlines = d["nlines"]
        L.nseg = d["nseg"]
        if L.nlines == 0:
            return
        cdef const double[:, ::1] seg = d["seg"]
        cdef const int64_t[::1] seg_line = d["seg_line"]
        cdef const double[::1] seg_ch0 = d["seg_ch0"]
        cdef const double[::1] seg_len = d["seg_len"]
        cdef const int64_t[::1] seg_last = d["seg_last"]
        cdef const int64_t[::1] line_s0 = d["line_s0"]
        cdef const double[:, ::1] lbox = d["lbox"]
        cdef const double[::1] height = d["height"]
        cdef const double[::1] capacity = d["capacity"]
        self._keep += [d[k] for k in ("seg", "seg_line", "seg_ch0", "seg_len", "seg_last",
                                      "line_s0", "lbox", "height", "capacity")]
        L.seg = &seg[0, 0]
        L.seg_line = &seg_line[0]
        L.seg_ch0 = &seg_ch0[0]
        L.seg_len = &seg_len[0]
        L.seg_last = &seg_last[0]
        L.line_s0 = &line_s0[0]
        L.lbox = &lbox[0, 0]
        L.height = &height[0]
        L.capacity = &capacity[0]
        for k in range(4):
            L.box[k] = d["box"][k]

    cdef _set_releases(self, dict releases):
        cdef Ctx* c = &self.c
        cdef const double[:, ::1] sources = releases["points"]
        cdef const double[::1] volumes = releases["volumes"]
        self._keep += [releases["points"], releases["volumes"]]
        c.sources = &sources[0, 0]
        c.n_sources = sources.shape[0]
        c.volumes = &volumes[0]
        c.n_volumes = volumes.shape[0]
        c.levers = NULL
        levers = releases.get("levers")
        if levers is not None:
            levers = np.ascontiguousarray(levers, dtype=np.float64)
            if levers.shape[0] != c.n_volumes:
                raise ValueError("releases: one lever scale per block volume")
            self._set_levers(levers)
        c.release_height = releases["height"]
        c.jitter = releases["jitter"]
        c.speed_jitter = releases["speed_jitter"]
        c.spin_jitter = releases["spin_jitter"]
        for k in range(3):
            c.velocity[k] = releases["velocity"][k]
            c.spin[k] = releases["spin"][k]

    cdef _set_levers(self, object levers):
        cdef const double[::1] lv = levers
        self._keep.append(levers)
        self.c.levers = &lv[0]

    cdef _set_rasters(self):
        shape = (self.c.grid.ny, self.c.grid.nx)
        self.passages = np.zeros(shape, dtype=np.float64)
        self.reach_count = np.zeros(shape, dtype=np.int64)
        self.max_energy = np.zeros(shape, dtype=np.float64)
        self.max_height = np.zeros(shape, dtype=np.float64)
        release_mark = np.zeros(shape, dtype=np.int64)
        self._keep.append(release_mark)
        cdef double[:, ::1] passages = self.passages
        cdef int64_t[:, ::1] reach_count = self.reach_count
        cdef double[:, ::1] max_energy = self.max_energy
        cdef double[:, ::1] max_height = self.max_height
        cdef int64_t[:, ::1] mark = release_mark
        self.c.rasters.passages = &passages[0, 0]
        self.c.rasters.reach_count = &reach_count[0, 0]
        self.c.rasters.max_energy = &max_energy[0, 0]
        self.c.rasters.max_height = &max_height[0, 0]
        self.c.rasters.release_mark = &mark[0, 0]

    cdef _allocate_buffers(self):
        cdef Ctx* c = &self.c
        cdef int rc = 0
        rc |= buf_init(&c.deposits, sizeof(DepositRec), 1024)
        rc |= buf_init(&c.crossings, sizeof(CrossingRec), 256)
        rc |= buf_init(&c.fence_events, sizeof(FenceRec), 64)
        rc |= buf_init(&c.stack, sizeof(Block), 256)
        rc |= buf_init(&c.fragment_volumes, sizeof(double), 256)
        rc |= buf_init(&c.traj_points, 3 * sizeof(double), 256)
        rc |= buf_init(&c.traj_index, 3 * sizeof(int64_t), 16)
        if rc != RC_OK:
            raise MemoryError("cannot allocate the simulation buffers")

    def keep_histograms(self, tuple energy, tuple height):
        """Keep per-cell weighted histograms of the entry energy (J) and height (m) of the
        fragments the reach and maxima count. Each layout is ``(edges, bins per decade)``:
        ``edges`` (n + 1,) float64, positive, ascending, about log-spaced at that density.
        The arrays, ``energy_histogram`` and ``height_histogram``, are (ny * nx, n + 2)
        float64, zero-filled (calloc: untouched pages cost no memory, a 200,000-cell DEM
        with 90 + 34 bins reserves 198 MB and commits only its reached cells' rows). Call
        before ``run``."""
        cdef Ctx* c = &self.c
        cdef int64_t ncell = c.grid.nx * c.grid.ny
        self.energy_histogram = self._hist_alloc(&c.rasters.energy_hist, ncell, energy)
        self.height_histogram = self._hist_alloc(&c.rasters.height_hist, ncell, height)

    cdef object _hist_alloc(self, Hist* hs, int64_t ncell, tuple layout):
        edges = np.ascontiguousarray(layout[0], dtype=np.float64)
        cdef const double[::1] ev = edges
        cdef double per_decade = layout[1]
        array = np.zeros((ncell, ev.shape[0] + 1), dtype=np.float64)
        cdef double[:, ::1] view = array
        self._keep.append(edges)
        hs.edges = &ev[0]
        hs.n = ev.shape[0] - 1
        hs.scale = per_decade * log10(2.0)
        hs.offset = per_decade * log10(ev[0])
        hs.counts = &view[0, 0]
        return array

    def __dealloc__(self):
        if self.materials_c != NULL:
            free(self.materials_c)
        buf_free(&self.c.deposits)
        buf_free(&self.c.crossings)
        buf_free(&self.c.fence_events)
        buf_free(&self.c.stack)
        buf_free(&self.c.fragment_volumes)
        buf_free(&self.c.traj_points)
        buf_free(&self.c.traj_index)
        buf_free(&self.c.split.worlds)
        buf_free(&self.c.split.deposit_world)
        buf_free(&self.c.split.crossing_world)
        buf_free(&self.c.split.fence_world)

    def params(self):
        """The run parameters as the kernel holds them: a dict with one key per ``ParamsC``
        field (``_types.pxd``), in SI units, the counterpart of
        :meth:`simulator.SimulationParams.kernel_dict`."""
        return self.c.params

    def run(self, int64_t start, int64_t n):
        """Simulate releases [start, start + n) (global indices)."""
        cdef int64_t k
        cdef int rc = RC_OK
        with nogil:
            for k in range(start, start + n):
                rc = run_release(&self.c, k)
                if rc != RC_OK:
                    break
        if rc == RC_NOMEM:
            raise MemoryError("out of memory while recording simulation outputs")
        elif rc != RC_OK:
            raise RuntimeError(f"simulation kernel failed (code {rc})")

    def counters(self):
        """Work counters (steps, impacts, fragments, breaks, cell entries, bisections, flight
        time in s, fragments stopped by the rolling friction) of everything run so far."""
        cdef Counters* t = &self.c.counters
        return dict(steps=t.steps, impacts=t.impacts, fragments=t.fragments,
                    represented_fragments=t.represented, breaks=t.breaks,
                    cells=t.cell_entries, bisections=t.bisections, flight_time=t.flight_time,
                    rolling_stops=t.rolling_stops)

    def collect(self):
        """(deposits, crossings, fence_events, trajectory points (m, 3), trajectory index
        (k, 3): release, fragment, first point) as raw numpy arrays."""
        dep = buf_to_array(&self.c.deposits, DEPOSIT_RAW)
        cro = buf_to_array(&self.c.crossings, CROSSING_RAW)
        fen = buf_to_array(&self.c.fence_events, FENCE_RAW)
        pts = buf_to_array(&self.c.traj_points, np.float64).reshape(-1, 3)
        idx = buf_to_array(&self.c.traj_index, np.int64).reshape(-1, 3)
        return dep, cro, fen, pts, idx

    def collect_worlds(self):
        """Release-level splitting's records: (worlds (WORLD_RAW), the world of every deposit,
        crossing and fence event (int64)), or None when splitting is off."""
        cdef SplitC* s = &self.c.split
        if not s.on:
            return None
        return (buf_to_array(&s.worlds, WORLD_RAW),
                buf_to_array(&s.deposit_world, np.int64),
                buf_to_array(&s.crossing_world, np.int64),
                buf_to_array(&s.fence_world, np.int64))

    def buffer_bytes(self):
        """Bytes held by the growable output buffers (memory grows only with outputs kept)."""
        cdef Ctx* c = &self.c
        return int(c.deposits.cap * c.deposits.rec + c.crossings.cap * c.crossings.rec
                   + c.fence_events.cap * c.fence_events.rec + c.stack.cap * c.stack.rec
                   + c.fragment_volumes.cap * c.fragment_volumes.rec
                   + c.traj_points.cap * c.traj_points.rec
                   + c.traj_index.cap * c.traj_index.rec
                   + c.split.worlds.cap * c.split.worlds.rec
                   + c.split.deposit_world.cap * c.split.deposit_world.rec
                   + c.split.crossing_world.cap * c.split.crossing_world.rec
                   + c.split.fence_world.cap * c.split.fence_world.rec)
