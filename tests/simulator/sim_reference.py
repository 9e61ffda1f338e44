"""A small pure-Python reference of the kernel's step, impact and release (no fences, lines or
rasters), written for clarity and checked against ``simulator._trajectory`` in the tests.

It follows the same algorithm and draw order as the kernel, so on small cases the two agree to
rounding. It is ~100-1000x slower: ``scripts/bench_simulator.py`` measures the ratio.
"""

from __future__ import annotations

import math

import numpy as np

M64 = (1 << 64) - 1


# ---- random streams -------------------------------------------------------------------------
class Stream:
    """splitmix64-seeded xoshiro256** keyed by (seed, release), as the kernel."""

    def __init__(self, seed: int, release: int):
        x = seed & M64
        x, h = self._splitmix(x)
        x = h ^ ((release * 0xD2B74407B1CE6E93) & M64)
        s = []
        for _ in range(4):
            x, v = self._splitmix(x)
            s.append(v)
        self.s = s

    @staticmethod
    def _splitmix(x):
        x = (x + 0x9E3779B97F4A7C15) & M64
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
        return x, z ^ (z >> 31)

    def next(self):
        s = self.s
        rotl = lambda x, k: ((x << k) | (x >> (64 - k))) & M64  # noqa: E731
        result = (rotl((s[1] * 5) & M64, 7) * 9) & M64
        t = (s[1] << 17) & M64
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
        return result

    def uniform(self):
        return (self.next() >> 11) * 2.0**-53


def child_key(parent: int, k: int) -> int:
    """The stream key of child ``k`` of the block keyed ``parent`` (the kernel's rr_child_key);
    released block k of a release has ``child_key(~release, k)``."""
    x = parent ^ (((k + 1) * 0xA24BAED4963EE407) & M64)
    return Stream._splitmix(x & M64)[1]


# ---- terrain --------------------------------------------------------------------------------
class Ground:
    def __init__(self, z, x0, y0, cs):
        self.z = np.asarray(z, dtype=float)
        self.x0, self.y0, self.cs = x0, y0, cs
        self.inv = 1.0 / cs
        self.ny, self.nx = self.z.shape

    def _patch(self, x, y):
        fx = (x - self.x0) * self.inv - 0.5
        fy = (self.y0 - y) * self.inv - 0.5
        j, i = math.floor(fx) if fx == fx else -1, math.floor(fy) if fy == fy else -1
        if j < 0 or i < 0:
            return None
        if j >= self.nx - 1:
            if j == self.nx - 1 and fx == j:
                j -= 1
            else:
                return None
        if i >= self.ny - 1:
            if i == self.ny - 1 and fy == i:
                i -= 1
            else:
                return None
        return i, j, fx - j, fy - i

    def height(self, x, y):
        p = self._patch(x, y)
        if p is None:
            return math.nan
        i, j, u, w = p
        z = self.z
        z00, z01, z10, z11 = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        return z00 + u * (z01 - z00) + w * ((z10 - z00) + u * (z00 - z01 - z10 + z11))

    def normal(self, x, y):
        p = self._patch(x, y)
        if p is None:
            return (0.0, 0.0, 1.0)
        i, j, u, w = p
        z = self.z
        z00, z01, z10, z11 = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        b, c, d = z01 - z00, z10 - z00, z00 - z01 - z10 + z11
        dzdx = (b + d * w) * self.inv
        dzdy = -(c + d * u) * self.inv
        inv = 1.0 / math.sqrt(dzdx * dzdx + dzdy * dzdy + 1.0)
        return (-dzdx * inv, -dzdy * inv, inv)


# ---- vectors --------------------------------------------------------------------------------
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def rotate(v, k, ang):
    c, s = math.cos(ang), math.sin(ang)
    kv = dot(k, v)
    kx = cross(k, v)
    return tuple(v[i] * c + kx[i] * s + k[i] * kv * (1.0 - c) for i in range(3))


def unit(v):
    n = math.sqrt(dot(v, v))
    return tuple(x / n for x in v) if n > 0 else tuple(v)


# ---- rebound --------------------------------------------------------------------------------
def rebound(v, w, n, R, V, m, u_slope, u_aspect, tilt=0.0, psi=0.0):
    """Same reading as the kernel (``tilt``, ``psi`` rad: the obstacle's tilt and azimuth);
    returns (v_out, w_out, vNr, kn, kt, theta_deg)."""
    speed2 = dot(v, v)
    speed = math.sqrt(speed2)
    nn = tuple(n)
    h = math.hypot(v[0], v[1])
    if h > 1e-12:
        alpha = m["slope_var"] * math.exp(-0.05 * V) * u_slope
        if alpha != 0.0:
            nn = rotate(nn, (v[1] / h, -v[0] / h, 0.0), alpha)
        beta = m["aspect_var"] * (2.0 * u_aspect - 1.0)
        if beta != 0.0:
            nn = rotate(nn, (v[0] / h, v[1] / h, 0.0), beta)
        if tilt != 0.0:
            ca, sa = math.cos(psi), math.sin(psi)
            nn = rotate(nn, ((ca * v[1] + sa * v[0]) / h, (sa * v[1] - ca * v[0]) / h, 0.0), tilt)
        nn = unit(nn)
    vn = dot(v, nn)
    if vn >= 0.0:
        nn = tuple(n)
        vn = min(dot(v, nn), 0.0)
    t = tuple(v[i] - vn * nn[i] for i in range(3))
    vL = math.sqrt(dot(t, t))
    if vL > 1e-12:
        eL = tuple(x / vL for x in t)
    else:
        vL = 0.0
        if abs(nn[0]) < 0.9:
            eL = unit((1.0 - nn[0] * nn[0], -nn[0] * nn[1], -nn[0] * nn[2]))
        else:
            eL = unit((-nn[1] * nn[0], 1.0 - nn[1] * nn[1], -nn[1] * nn[2]))
    eT = cross(nn, eL)
    wL, wT = dot(w, eL), dot(w, eT)
    theta = math.degrees(math.asin(min(1.0, -vn / speed))) if speed > 0 else 0.0
    if theta > 1e-9:
        kn = min(m["kna"] * theta ** m["knb"], m["kn_max"])
    else:
        kn = m["kn_max"]
    kn = max(kn, 0.0)
    alpha = m.get("kt_size_exponent", 1.0)
    ed = R * vn * vn if alpha == 1.0 else R ** alpha * vn * vn
    kt = m["et05"] / (ed + m["et05"])
    vTr = kt * (-(2.0 / 7.0) * R * wL)
    RwLr = -vTr
    vLr = kt * ((5.0 / 7.0) * vL + (2.0 / 7.0) * R * wT)
    RwTr = vLr
    vNr = -kn * vn
    e_in = 0.5 * speed2 + 0.2 * R * R * dot(w, w)
    e_tan = 0.5 * (vLr * vLr + vTr * vTr) + 0.2 * (RwLr * RwLr + RwTr * RwTr)
    if e_tan + 0.5 * vNr * vNr > e_in:
        nd = 2.0 * (e_in - e_tan) * (1.0 - 1e-14)
        vNr = math.sqrt(nd) if nd > 0 else 0.0
    vo = [vLr * eL[i] + vTr * eT[i] + vNr * nn[i] for i in range(3)]
    wo = [(RwLr * eL[i] + RwTr * eT[i]) / R for i in range(3)] if R > 0 else list(w)
    vt = dot(vo, n)
    if vt < 0:
        vo = [vo[i] - 2.0 * vt * n[i] for i in range(3)]
    return tuple(vo), tuple(wo), vNr, kn, kt, theta


# ---- per-block latent factor, obstacles, lateral deviation (docs/adr/0015) -------------------
LATENT_SALT = 0x2545F4914F6CDD1D
OBSTACLE_SALT = 0x9FB21C651E98DF25
DEVIATION_SALT = 0xC2B2AE3D27D4EB4F
ECCENTRIC_SALT = 0x85EBCA77C2B2AE63
AZIMUTH_SALT = 0x165667B19E3779F9


def latent_factor(key, sigma):
    """exp(sigma Z), Z by Box-Muller from two hashed uniforms of the key; kept in 32 bits."""
    if not sigma > 0.0:
        return 1.0
    u1 = hash_uniform(key ^ LATENT_SALT, 0)
    u2 = hash_uniform(key ^ LATENT_SALT, 1)
    z = math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)
    return float(np.float32(math.exp(sigma * z)))


def obstacle(m, R, key, j, v, n):
    """(tilt, azimuth) rad of the obstacle met at impact j (0, 0 without obstacles)."""
    rg = (m.get("rg70", 0.0), m.get("rg20", 0.0), m.get("rg10", 0.0))
    if not any(x > 0.0 for x in rg):
        return 0.0, 0.0
    u = hash_uniform(key ^ OBSTACLE_SALT, j)
    h = rg[0] if u < 0.7 else (rg[1] if u < 0.9 else rg[2])
    if not h > 0.0:
        return 0.0, 0.0
    tilt = math.atan(h / R)
    vn = dot(v, n)
    t = tuple(v[i] - vn * n[i] for i in range(3))
    a = -vn * math.cos(tilt)
    b = math.sqrt(dot(t, t)) * math.sin(tilt)
    if not a + b > 0.0:
        return tilt, 0.0
    ka = key ^ AZIMUTH_SALT
    for i in range(16):
        psi = math.pi * (2.0 * hash_uniform(ka, 32 * j + 2 * i) - 1.0)
        if hash_uniform(ka, 32 * j + 2 * i + 1) * (a + b) < a + b * math.cos(psi):
            return tilt, psi
    return tilt, 0.0


# ---- rolling resistance ---------------------------------------------------------------------
def rolling_factor(v, w, n, R, dist, m, g):
    """Factor (0..1) on the incoming velocity and spin for the work of rolling friction over
    the hop ending at this impact: in the rolling regime (hop apex v_N^2 / (2 g cos beta) <=
    rolling_hop, m) the incoming kinetic energy per unit mass loses mu_r g cos(beta) dist;
    0 when that uses it all up."""
    mu = m.get("rolling_friction", 0.0)
    if not mu > 0.0:
        return 1.0
    cosb = n[2]
    vni = dot(v, n)
    if vni * vni > 2.0 * g * cosb * m.get("rolling_hop", 0.5):
        return 1.0
    ek = 0.5 * dot(v, v) + 0.2 * R * R * dot(w, w)
    wf = (mu + m.get("rolling_roughness", 0.0) / R) * g * cosb * dist
    if not wf < ek:
        return 0.0
    return math.sqrt(1.0 - wf / ek)


def rolling_factor_layer(v, w, n, R, dist, m, g):
    """PROPOSAL (docs/adr/0009), not in the kernel: ADR 0006's factor with a continuous
    rolling regime. The friction acts on the part of the hop that runs within ``rolling_hop``
    (h_r) of the ground: the whole chord when the hop's apex H = v_N^2 / (2 g cos beta) is at
    most h_r (ADR 0006 unchanged), else the share 1 - sqrt(1 - h_r / H) of it (the horizontal
    share of a parabola of apex H below the height h_r). No step at H = h_r; -> h_r / (2 H)
    for high hops."""
    mu = m.get("rolling_friction", 0.0)
    if not mu > 0.0:
        return 1.0
    cosb = n[2]
    vni = dot(v, n)
    hop = m.get("rolling_hop", 0.5)
    apex = vni * vni / (2.0 * g * cosb)
    share = 1.0 if apex <= hop else 1.0 - math.sqrt(1.0 - hop / apex)
    ek = 0.5 * dot(v, v) + 0.2 * R * R * dot(w, w)
    wf = (mu + m.get("rolling_roughness", 0.0) / R) * g * cosb * dist * share
    if not wf < ek:
        return 0.0
    return math.sqrt(1.0 - wf / ek)


# ---- fragmentation (RockGIS reading) ----------------------------------------------------------
def fragment_volumes(V, ekn, m, v_min):
    ia = 6.0 * V ** (2.0 / 3.0)
    na = m["a1"] * ekn ** m["a2"] if ekn > 0 else 0.0
    r = na / (ia + na) if ia + na > 0 else 0.0
    b = max(m["b1"] * r + m["b2"], 1.0)
    q = min(max(m["q1"] * r + m["q2"], 0.0), 1.0)
    if not r > m["break_ratio"]:
        return []
    s = m.get("scale_exponent")
    if s is None:
        lmax = q
        df = 3.0 + math.log(1.0 - q) / math.log(b) if (b > 1.0 and q < 1.0) else -math.inf
    else:
        bs = b**s
        lmax = min(q * bs, 1.0)
        arg = bs - lmax
        df = 3.0 + math.log(arg) / math.log(b) if (b > 1.0 and arg > 0) else -math.inf
    if not lmax > 0.0 or lmax >= 1.0 or V * lmax < v_min:
        return []
    expo = -1.0 / df if (df > 0 and math.isfinite(df)) else -math.inf
    out, total, k = [], 0.0, 1
    while True:
        if k == 1:
            vn = V * lmax
        elif expo == -math.inf:
            break
        else:
            vn = V * lmax * float(k) ** expo
        if not vn >= v_min or total + vn >= V:
            break
        out.append(vn)
        total += vn
        k += 1
    rem = V - total
    if rem >= v_min and rem > 1e-12 * V:
        out.append(rem)
    elif rem > 0:
        out[0] += rem
    return out if len(out) >= 2 else []


def cone_dir(a, cos_half, u1, u2):
    z = 1.0 - (1.0 - cos_half) * u1
    s = math.sqrt(max(0.0, 1.0 - z * z))
    phi = 2.0 * math.pi * u2
    cx, cy = s * math.cos(phi), s * math.sin(phi)
    sign = 1.0 if a[2] >= 0 else -1.0
    aa = -1.0 / (sign + a[2])
    bb = a[0] * a[1] * aa
    e1 = (1.0 + sign * a[0] * a[0] * aa, sign * bb, -sign * a[0])
    e2 = (bb, sign + a[1] * a[1] * aa, -a[1])
    return tuple(cx * e1[i] + cy * e2[i] + z * a[i] for i in range(3))


# ---- one fragment and one release -------------------------------------------------------------
def fly(gr, b, seed, P, m, grad_max, stack, next_id, out, tiles=None, tile=8):
    """Mirror of the kernel's ``fly`` without fences, lines and rasters; the block draws from
    its own stream, keyed by (seed, its key). Each step: its length, the flight to the ground
    or to the step's end; at a contact the impact (rolling resistance, the rebound, a break-up
    whose fragments go on ``stack``) and the stop checks."""
    rng = Stream(seed, b["key"])
    # the previous contact point (m), for rolling friction: where the block starts
    flight = {"small": 0, "v_ref": 0.0, "prev": (b["x"], b["y"], b["z"])}
    h0, status = _start_height(gr, b)
    steps = 0
    while status is None:
        if b["t"] >= P["max_time"]:
            status = 3
            break
        tau = _step_length(gr, b, P, h0, grad_max, tiles, tile)
        steps += 1
        h0, contact, exit_flag = _advance(gr, b, P, tau, h0)
        if exit_flag:
            status = 2
            break
        if not contact:
            continue
        b["impacts"] += 1
        if b["impacts"] > P["max_impacts"]:
            status = 3
            break
        status, kids = _impact(gr, b, P, m, rng, flight, next_id)
        if kids:
            stack.extend(reversed(kids))
            return steps
    out.append(
        (b["x"], b["y"], b["z"], b["volume"], b["fragment"], b["parent"], b["generation"], status)
    )
    return steps


def _start_height(gr, b):
    """The block's height above the ground (m) at its start, and status 2 (exited) when it
    starts off the DEM; a block below the ground is lifted onto it."""
    h0 = b["z"] - gr.height(b["x"], b["y"])
    if not h0 == h0:
        return h0, 2
    if h0 < 0:
        b["z"] -= h0
        h0 = 0.0
    return h0, None


def _step_length(gr, b, P, h0, grad_max, tiles, tile):
    """The step (s): ``dt``, or with ``adaptive`` the longest step that cannot reach the
    ground (from the DEM's steepest gradient, or its tile's), at most ``max_step``; never past
    ``max_time``."""
    g = P["gravity"]
    tau = P["dt"]
    if P["adaptive"]:
        vh = math.hypot(b["vx"], b["vy"])
        hmax = math.inf
        a = grad_max * vh - b["vz"]
        if tiles is not None:
            tfx = math.floor(((b["x"] - gr.x0) * gr.inv - 0.5) / tile)
            tfy = math.floor(((gr.y0 - b["y"]) * gr.inv - 0.5) / tile)
            if 0 <= tfx < tiles.shape[1] and 0 <= tfy < tiles.shape[0]:
                tb = tiles[tfy, tfx]
                a = (
                    (tb[1] * b["vx"] if b["vx"] > 0 else tb[0] * b["vx"])
                    + (tb[3] * b["vy"] if b["vy"] > 0 else tb[2] * b["vy"])
                    - b["vz"]
                )
                if vh > 0:
                    hmax = tile * gr.cs / vh
        disc = a * a + 2.0 * g * h0
        tsafe = 2.0 * h0 / (a + math.sqrt(disc)) if a >= 0 else (-a + math.sqrt(disc)) / g
        tsafe *= 0.9
        tsafe = min(tsafe, hmax)
        if tsafe > tau:
            tau = min(tsafe, P["max_step"])
    if b["t"] + tau > P["max_time"]:
        tau = P["max_time"] - b["t"]
    return tau


def _height_at(gr, b, g, t):
    """The block's height above the ground (m) ``t`` s into the current step."""
    return (b["z"] + b["vz"] * t - 0.5 * g * t * t) - gr.height(
        b["x"] + b["vx"] * t, b["y"] + b["vy"] * t
    )


def _ground_crossing(gr, b, P, tau, h0):
    """Bisection for the last time of the step still above the ground: (that time s, the
    height there m, the first time found below it s)."""
    g = P["gravity"]
    lo, hi, hlo = 0.0, tau, h0
    sb = math.sqrt(b["vx"] ** 2 + b["vy"] ** 2 + b["vz"] ** 2) + g * tau
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        hm = _height_at(gr, b, g, mid)
        if hm >= 0.0:
            lo, hlo = mid, hm
        else:
            hi = mid
        if (hi - lo) * sb < P["contact_tolerance"] and hlo < P["contact_tolerance"]:
            break
    return lo, hlo, hi


def _advance(gr, b, P, tau, h0):
    """Fly ``b`` one step of ``tau`` s, or to where it meets the ground; returns its height
    above the ground (m), whether it is in contact, and whether it left the DEM."""
    g = P["gravity"]
    x1 = b["x"] + b["vx"] * tau
    y1 = b["y"] + b["vy"] * tau
    z1 = b["z"] + b["vz"] * tau - 0.5 * g * tau * tau
    h1 = z1 - gr.height(x1, y1)
    contact = exit_flag = False
    if not h1 >= 0.0:
        tau, h1, hi = _ground_crossing(gr, b, P, tau, h0)
        x1 = b["x"] + b["vx"] * tau
        y1 = b["y"] + b["vy"] * tau
        z1 = b["z"] + b["vz"] * tau - 0.5 * g * tau * tau
        if h1 < P["contact_tolerance"]:
            contact = True
        else:
            hm = _height_at(gr, b, g, hi)
            exit_flag = hm != hm
            contact = not exit_flag
    b["x"], b["y"], b["z"] = x1, y1, z1
    b["vz"] -= g * tau
    b["t"] += tau
    return h1, contact, exit_flag


def _impact(gr, b, P, m, rng, flight, next_id):
    """One contact: rolling resistance since the previous contact, the rebound, then a
    break-up or the stop checks. Returns (status or None, the fragments or None)."""
    g = P["gravity"]
    nrm = gr.normal(b["x"], b["y"])
    vin = (b["vx"], b["vy"], b["vz"])
    win = (b["wx"], b["wy"], b["wz"])
    vni = dot(vin, nrm)
    flight_hop = vni * vni > 2.0 * g * nrm[2] * m.get("rolling_hop", 0.5)
    fac = b.get("factor", 1.0)
    mat = m
    m = dict(m, rolling_friction=m.get("rolling_friction", 0.0) * fac, et05=m["et05"] / fac)
    rest_mu = rest_coefficient(P, m, b["radius"])
    stop_ok = rest_mu == 0.0 or can_rest(nrm, rest_mu)
    if m.get("rolling_friction", 0.0) > 0.0:
        prev = flight["prev"]
        dx, dy, dz = b["x"] - prev[0], b["y"] - prev[1], b["z"] - prev[2]
        f = rolling_factor(vin, win, nrm, b["radius"], math.sqrt(dx * dx + dy * dy + dz * dz), m, g)
        if f == 0.0 and stop_ok:
            return 0, None
        if f < 1.0:
            vin = tuple(f * x for x in vin)
            win = tuple(f * x for x in win)
    flight["prev"] = (b["x"], b["y"], b["z"])
    u1 = rng.uniform()
    u2 = rng.uniform()
    tilt, psi = obstacle(m, b["radius"], b["key"], b["impacts"], vin, nrm) if flight_hop else (0, 0)
    v, w, vnr, *_ = rebound(vin, win, nrm, b["radius"], b["volume"], m, u1, u2, tilt, psi)
    ecc = m.get("eccentricity", 0.0)
    if b.get("lever", 0.0) > 0.0:  # the block's own lever scale (docs/adr/0021)
        ecc = b["lever"] * m.get("lever_share", 1.0)
    if flight_hop and ecc > 0.0 and -vni > 0.0:
        lever = ecc * (
            2.0 * hash_uniform(b["key"] ^ ECCENTRIC_SALT, b["impacts"]) - 1.0)
        e_in = 0.5 * dot(vin, vin) + 0.2 * b["radius"] ** 2 * dot(win, win)
        v, w = eccentric(v, w, nrm, b["radius"], -vni, vnr, lever, e_in)
    if flight_hop and m.get("deviation", 0.0) > 0.0:
        ang = m["deviation"] * (2.0 * hash_uniform(b["key"] ^ DEVIATION_SALT, b["impacts"]) - 1.0)
        v, w = rotate(v, nrm, ang), rotate(w, nrm, ang)
    m = mat
    b["vx"], b["vy"], b["vz"] = v
    b["wx"], b["wy"], b["wz"] = w
    sp = math.sqrt(dot(v, v))
    if P["fragmentation"]:
        kids = _break_up(b, P, m, rng, v, vnr, sp, nrm, next_id)
        if kids:
            return None, kids
    if not stop_ok and sp < P["stop_speed"]:
        roll_on(b, nrm, rest_mu, P)
    return _stop_check(b, P, v, sp, nrm, flight, stop_ok), None


def _break_up(b, P, m, rng, v, vnr, sp, nrm, next_id):
    """The fragments of ``b`` if the impact breaks it (two or more volumes), else None: each
    with its own key, radius and id, thrown into the cone around the rebound direction (not
    into the ground), with the rebound speed less the energy lost."""
    mass = P["density"] * b["volume"]
    vols = fragment_volumes(b["volume"], 0.5 * mass * vnr * vnr, m, P["min_fragment_volume"])
    if len(vols) < 2:
        return None
    fs = sp * math.sqrt(1.0 - m["energy_loss"])
    axis = tuple(x / sp for x in v) if sp > 0 else (0.0, 0.0, 1.0)
    ch = math.cos(0.5 * math.radians(m["cone_deg"]))
    sl = math.sin(math.radians(m["cone_limit_deg"]))
    kids = []
    for idx, vol in enumerate(vols):
        c = dict(b)
        c["key"] = child_key(b["key"], idx)
        c["volume"] = vol
        c["radius"] = (0.75 * vol / math.pi) ** (1.0 / 3.0)
        c["fragment"] = next_id[0]
        next_id[0] += 1
        c["parent"] = b["fragment"]
        c["generation"] = b["generation"] + 1
        if sp > 0:
            d = _cone_draw(axis, ch, sl, nrm, rng)
            c["vx"], c["vy"], c["vz"] = (fs * d[0], fs * d[1], fs * d[2])
        else:
            c["vx"] = c["vy"] = c["vz"] = 0.0
        c["wx"], c["wy"], c["wz"] = (
            m["spin_factor"] * b["wx"],
            m["spin_factor"] * b["wy"],
            m["spin_factor"] * b["wz"],
        )
        kids.append(c)
    return kids


def _cone_draw(axis, ch, sl, nrm, rng):
    """A direction in the cone of half-angle cosine ``ch`` around ``axis`` that leaves the
    ground at least at sine ``sl``; after 64 draws, the axis itself."""
    tries = 0
    while True:
        d = cone_dir(axis, ch, rng.uniform(), rng.uniform())
        tries += 1
        if dot(d, nrm) >= sl:
            return d
        if tries >= 64:
            return axis


def can_rest(nrm, mu):
    """A block of rolling coefficient ``mu`` (-) can rest on ground of unit normal ``nrm``:
    tan(slope) <= mu (docs/adr/0021)."""
    return math.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1]) <= mu * nrm[2]


def rest_coefficient(P, m, R):
    """The rolling coefficient holding a block of radius ``R`` (m) at rest on material ``m``
    (its rolling coefficient already times the block's factor) under ``rest_stop``; 0 when
    the rule is off or the material has no rolling resistance (docs/adr/0021)."""
    if not P.get("rest_stop", 0) or not m.get("rolling_friction", 0.0) > 0.0:
        return 0.0
    return m["rolling_friction"] + m.get("rolling_roughness", 0.0) / R


def roll_on(b, nrm, mu, P):
    """Mirror of the kernel's ``roll_on``: the speed of one base step rolling down the plane
    (a = g (sin beta - mu cos beta) / 1.4) added along the steepest descent, spin rolling."""
    sb = math.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1])
    if not sb > 0.0:
        return
    a = P["gravity"] * (sb - mu * nrm[2]) / 1.4
    if not a > 0.0:
        return
    dv = a * P["dt"] / sb
    b["vx"] += dv * nrm[0] * nrm[2]
    b["vy"] += dv * nrm[1] * nrm[2]
    b["vz"] += dv * (nrm[2] * nrm[2] - 1.0)
    R = b["radius"]
    b["wx"] = (nrm[1] * b["vz"] - nrm[2] * b["vy"]) / R
    b["wy"] = (nrm[2] * b["vx"] - nrm[0] * b["vz"]) / R
    b["wz"] = (nrm[0] * b["vy"] - nrm[1] * b["vx"]) / R


def _stop_check(b, P, v, sp, nrm, flight, stop_ok=True):
    """Status 0 (stopped) below the stop speed, or after ``settle_hops`` hops in a row lower
    than ``settle_height`` none faster than the first; else None. ``stop_ok`` False
    (:func:`can_rest` under ``rest_stop``): the speed rule does not stop it, and moving up
    the slope the small hops are counted afresh."""
    g = P["gravity"]
    if not stop_ok:
        if v[0] * nrm[0] + v[1] * nrm[1] < 0.0:
            flight["small"] = 0
            return None
    elif sp < P["stop_speed"]:
        return 0
    vnt = dot(v, nrm)
    if vnt * vnt / (2.0 * g) < P["settle_height"]:
        if flight["small"] == 0:
            flight["v_ref"] = sp
        flight["small"] += 1
        if flight["small"] >= P["settle_hops"]:
            if sp <= flight["v_ref"]:
                return 0
            flight["small"] = 0
    else:
        flight["small"] = 0
    return None


def simulate_release(
    z,
    x0,
    y0,
    cs,
    grad_max,
    points,
    volumes,
    height,
    v0,
    w0,
    jitter,
    speed_jitter,
    spin_jitter,
    P,
    m,
    seed,
    release,
    tiles=None,
    tile=8,
    levers=None,
):
    """Deposits [(x, y, z, volume, fragment, parent, generation, status), ...] of one release
    and the number of flight steps. ``levers``: the blocks' lever scales (-, docs/adr/0021),
    inherited by their fragments."""
    gr = Ground(z, x0, y0, cs)
    rng = Stream(seed, release)
    sp = points[release % len(points)]
    out, next_id, steps = [], [0], 0
    for k, vol in enumerate(volumes):
        r = jitter * math.sqrt(rng.uniform())
        phi = 2.0 * math.pi * rng.uniform()
        b = dict(x=sp[0] + r * math.cos(phi), y=sp[1] + r * math.sin(phi), t=0.0, impacts=0)
        b["vx"] = v0[0] + speed_jitter * (2.0 * rng.uniform() - 1.0)
        b["vy"] = v0[1] + speed_jitter * (2.0 * rng.uniform() - 1.0)
        b["vz"] = v0[2] + speed_jitter * (2.0 * rng.uniform() - 1.0)
        b["wx"] = w0[0] + spin_jitter * (2.0 * rng.uniform() - 1.0)
        b["wy"] = w0[1] + spin_jitter * (2.0 * rng.uniform() - 1.0)
        b["wz"] = w0[2] + spin_jitter * (2.0 * rng.uniform() - 1.0)
        b["z"] = gr.height(b["x"], b["y"]) + height
        b["volume"] = vol
        b["radius"] = (0.75 * vol / math.pi) ** (1.0 / 3.0)
        b["fragment"] = next_id[0]
        next_id[0] += 1
        b["parent"] = -1
        b["generation"] = 0
        b["key"] = child_key(~release & M64, k)
        b["factor"] = latent_factor(b["key"], P.get("block_sigma", 0.0))
        b["lever"] = 0.0 if levers is None else float(levers[k])
        stack = []
        steps += fly(gr, b, seed, P, m, grad_max, stack, next_id, out, tiles, tile)
        while stack:
            steps += fly(gr, stack.pop(), seed, P, m, grad_max, stack, next_id, out, tiles, tile)
    return out, steps


# ---- bounded tracking (docs/adr/0010): which fragments of one break fly, and their weights
BUNDLE_SALT = 0x5851F42D4C957F2D
ROULETTE_SALT = 0x14057B7EF767814F
NBIN = 32
NSPLIT = 8


def hash_uniform(key: int, j: int) -> float:
    """U[0, 1) from a hash of (key, j), as the kernel's hash_uniform."""
    return (child_key(key & M64, j) >> 11) * 2.0**-53


def bundles(
    volumes,
    track,
    weight=1.0,
    quantum=0.0,
    bundle_ratio=4.0,
    key=0,
    track_volume=math.inf,
    harm_split=1,
):
    """The fragments of one break that fly in bounded tracking: [(index, weight)].

    A fragment at least ``track`` (m3) big of a parent of weight 1 flies one by one with
    weight 1. The others fall in volume bins j = floor(ln(track / v) / ln(bundle_ratio)),
    harmful ones (at least ``track_volume``) apart from the others; the members of a pair
    (bin, harmful), in creation order, are cut into ``groups`` sub-bundles of consecutive
    members (up to ``harm_split`` for harmful pairs, else 1): member of rank r goes to
    ``r * groups // members``. A sub-bundle of total volume V flies with probability
    min(1, weight * V / quantum), then as its member k picked with
    probability v_k / V (the first k whose running sum of v / V exceeds a hashed uniform),
    with the weight weight * (V / v_k) / keep rounded to a multiple of 2^-10."""
    pairs = {}
    for k, v in enumerate(volumes):
        if weight == 1.0 and v >= track:
            continue
        j = int(math.log(track / v) * (1.0 / math.log(bundle_ratio)))  # as the kernel
        j = min(max(j, 0), NBIN - 1)
        pairs.setdefault(2 * j + (1 if v >= track_volume else 0), []).append(k)
    slots = {}
    for pair, ks in pairs.items():
        groups = min(len(ks), harm_split) if pair % 2 == 1 and len(ks) > 1 else 1
        for rank, k in enumerate(ks):
            slots.setdefault(NSPLIT * pair + (rank * groups) // len(ks), []).append(k)
    chosen = {}
    for slot, ks in slots.items():
        vol = sum(volumes[k] for k in ks)
        mass = weight * vol
        keep = 1.0
        if mass < quantum:
            keep = mass / quantum
            if hash_uniform(key ^ ROULETTE_SALT, slot) >= keep:
                continue
        draw = hash_uniform(key ^ BUNDLE_SALT, slot)
        cum = 0.0
        for k in ks:
            cum += volumes[k] / vol
            if cum > draw or k == ks[-1]:
                w = weight * (vol / volumes[k]) / keep
                chosen[k] = math.floor(w * 1024.0 + 0.5) / 1024.0
                break
    out = []
    for k, v in enumerate(volumes):
        if weight == 1.0 and v >= track:
            out.append((k, weight))
        elif k in chosen:
            out.append((k, chosen[k]))
    return out


def eccentric(v, w, n, R, vni, vnr, lever, e_in):
    """Mirror of the kernel's ``eccentric`` (docs/adr/0020): the off-centre impact after a
    rebound; returns (v, w)."""
    if lever == 0.0 or R <= 0.0:
        return v, w
    vn = dot(v, n)
    t = tuple(v[i] - vn * n[i] for i in range(3))
    tn = math.sqrt(dot(t, t))
    if tn < 1e-9:
        return v, w
    a = lever * lever / 0.4
    p = (vni + vnr) / (1.0 + a)
    out = max(p - vni, 0.0)
    v = tuple(v[i] + (out - vn) * n[i] for i in range(3))
    ax = ((n[1] * t[2] - n[2] * t[1]) / tn, (n[2] * t[0] - n[0] * t[2]) / tn,
          (n[0] * t[1] - n[1] * t[0]) / tn)
    dw = p * lever / (0.4 * R)
    w = tuple(w[i] + dw * ax[i] for i in range(3))
    e_out = 0.5 * dot(v, v) + 0.2 * R * R * dot(w, w)
    if e_out > e_in:
        f = math.sqrt(e_in / e_out) * (1.0 - 1e-14)
        v, w = tuple(f * x for x in v), tuple(f * x for x in w)
    return v, w
