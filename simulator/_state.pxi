# --------------------------------------------------------------------------------------------
# The run's C state: what ``Engine`` hands the nogil code (lines, rasters, counters, buffers,
# releases in ``Ctx``), and what one fragment's flight and one of its steps share.
# --------------------------------------------------------------------------------------------
cdef struct Lines:
    # Polylines cut into segments: the control lines, or the fences (with height and capacity).
    int64_t nlines, nseg
    const double* seg        # (nseg, 4): ax, ay, bx, by (m)
    const int64_t* seg_line  # (nseg,) line index
    const double* seg_ch0    # (nseg,) chainage at a (m)
    const double* seg_len    # (nseg,) segment length (m)
    const int64_t* seg_last  # (nseg,) 1 on the last segment of its line (closed at b)
    const int64_t* line_s0   # (nlines+1,) first segment of each line
    const double* lbox       # (nlines, 4): xmin, ymin, xmax, ymax (m)
    double box[4]            # m, union of lbox
    const double* height     # fences: (nlines,) m
    const double* capacity   # fences: (nlines,) J


cdef double TWO_M52 = 1.0 / 4503599627370496.0     # 2^-52: a double's bits -> log2 guess


cdef struct Hist:
    # A per-cell weighted histogram on log-spaced bins (layouts: simulator/percentiles.py).
    double* counts           # (ncell, nbin) real fragments per bin, or NULL: not kept
    const double* edges      # (n + 1) ascending bin edges (the quantity's unit: J, m)
    int64_t n                # log bins; nbin = n + 2: bin 0 below edges[0], n+1 from edges[n]
    double scale, offset     # first guess of the edge below x: log2(x) * scale - offset


cdef struct Rasters:
    # (ny*nx) rasters of the DEM's grid, filled as fragments enter cells.
    double* passages         # real fragments' entries (sum of weights)
    int64_t* reach_count     # releases that reached the cell (fragments >= raster_volume)
    double* max_energy       # J, largest kinetic energy in the cell
    double* max_height       # m, largest passing height above the ground
    int64_t* release_mark    # last release (+1) that touched the cell (counts it once)
    Hist energy_hist         # entry kinetic energy (J) per cell, docs/adr/0014
    Hist height_hist         # entry height above the ground (m) per cell


cdef struct Counters:
    # Work done so far (``Engine.counters``).
    int64_t steps            # flight steps
    int64_t impacts          # ground impacts
    int64_t fragments        # particles flown (released blocks and fragments)
    int64_t breaks           # impacts that broke the block
    int64_t cell_entries     # raster cells entered
    int64_t bisections       # contact-search halvings
    double represented       # real fragments the flown particles stand for (sum of weights)
    int64_t rolling_stops    # fragments stopped by the rolling friction (energy used up)
    double flight_time       # s, summed over particles


cdef struct Ctx:
    # One run: everything the nogil code reads and writes.
    Grid grid
    const MaterialC* materials   # (n_materials,): index 0 is the default material
    int64_t n_materials
    ParamsC params
    Lines lines              # control lines (every crossing recorded)
    Lines fences
    Rasters rasters
    Counters counters
    Buf deposits             # DepositRec
    Buf crossings            # CrossingRec
    Buf fence_events         # FenceRec
    Buf stack                # Block: fragments waiting to fly (depth first)
    Buf fragment_volumes     # double, m^3: the fragments of the current break
    Buf traj_points          # 3 doubles, m: the kept trajectories' points
    Buf traj_index           # 3 int64: release, fragment, first point of each kept trajectory
    # releases
    const double* sources    # (n_sources, 2) m: release k starts from source k % n_sources
    int64_t n_sources
    const double* volumes    # (n_volumes,) m^3: the blocks of one release
    int64_t n_volumes
    const double* levers     # (n_volumes,) -: the blocks' lever scales (docs/adr/0021), or NULL
    # -, the lever scale of the released block in flight and of its fragments (0: none; the
    # stack is emptied before the next block is released)
    double lever
    double release_height    # m above the ground
    double jitter            # m, radius of the start disc
    double speed_jitter      # m/s, per velocity component
    double spin_jitter       # rad/s, per spin component
    double velocity[3]       # m/s, initial velocity
    double spin[3]           # rad/s, initial spin
    uint64_t seed
    Rng flight_rng           # the stream of the fragment in flight (see ``fly``)
    int64_t keep_upto        # trajectories kept for releases < keep_upto
    int64_t keep_fragments   # ... and for fragments (ids) < keep_fragments; <= 0: every one
    SplitC split             # release-level splitting (_splitting.pxi; on = 0: off)


cdef struct Flight:
    # What the steps of one fragment's flight share (``fly``'s state); SI units.
    double mass              # kg
    double ia                # m^2, I_a = 6 V^(2/3) of the fragmentation law (-1: not yet)
    double erot              # J, rotational kinetic energy
    double h0                # m, height above the ground at the start of the step
    double px, py, pz        # m, previous contact point (the rolling friction's distance)
    # cells, the block's grid coordinates (x - x0)/cs, (y0 - y)/cs, their floors and its
    # flat cell index (-1 off the grid), set once per position by ``locate``: its slope
    # tile, the dda walk, the rasters and the impact's material use them
    double cx, cy
    int64_t col, row, cell
    double skip_eps          # m, ignore a fence crossing this close to the step start
    double v_ref             # m/s, speed at the first of the current run of small hops
    int64_t small_hops       # consecutive small hops
    int64_t mark             # release + 1: the rasters' "touched by this release" mark
    int64_t release          # global release index
    int64_t fence_line       # the fence the step ends on
    int keep                 # 1: record the trajectory
    int status               # -1 in flight, else ST_*


cdef struct Step:
    # One flight step: from the block's state over tau, possibly cut short.
    double tau               # s
    double x1, y1, z1        # m, end of the step
    double h1                # m, height above the ground at the end
    double s_end             # (0, 1], the fraction of tau flown (a fence or the edge cut it)
    int contact              # 1: the step ends on the ground (an impact follows)
    int exit_flag            # 1: no ground found at the contact; 2: left the grid on the way
    int fence_hit            # 1: the step ends on fence ``Flight.fence_line``
