"""The duct-flow formulas behind the paper's stable aggregation distribution map (Wang et al. 2023,
section 4.1, Eq. 27, Fig. 9 and Figs. S4-S6). Importable, no plotting; SI units throughout.

- `duct_velocity(y, z, ...)`: the exact fully developed velocity in a rectangular duct driven by a
  pressure gradient G = -dp/dx (the Fourier series of /work/shared/reference/physics.md section 2,
  the same solution as the paper's Eq. 24 written from the duct's centre), with y, z measured
  from the centreline. Square duct of side W: u_max = 0.0736714 G W^2/mu,
  u_mean = 0.0351443 G W^2/mu.
- `reynolds_number(...)`: Re = u_mean W / nu.
- `force_ratio(...)`: Eq. 27, R_F = F_D / F_C = mu d_s |dU| / (gamma r_e), d_s the smaller
  diameter, r_e = r1 r2 / (r1 + r2) the pair's equivalent radius.
- `upper_limit`, `lower_limit`, `stable_limits`: the limit curves of the map. For an agglomerate
  centre at distance c from the centreline, a member at distance s stays when
  R_F(|u(c) - u(s)|) <= 1, i.e. |u(c) - u(s)| <= dU_crit = gamma r_e / (mu d_s).
  Upper limit s_up(c) >= c: u(c) - u(s_up) = dU_crit, capped at W/2 - r (the farthest a member
  centre can be along the line) where the velocity never drops that much. Lower limit
  s_lo(c) <= c: u(s_lo) - u(c) = dU_crit, 0 where even the centreline's speed is within dU_crit.

Which profile u(s). The paper computes the velocities "using Poiseuille's law" and plots the map
against the scalar distance from the centreline, so a one-dimensional profile u(s) is needed; the
paper does not say which. Here u(s) is the exact duct velocity along the mid-plane line from the
centre towards the middle of a face (y = s, z = 0; `angle` = 0), because
  1. it is the profile the paper itself shows (its Fig. 4: "along the y direction in the z plane
     passing through the central line", parabola-like), and the map's axes reach the wall
     distance W/2 only along this line;
  2. the velocity falls fastest with distance along the mid-plane lines (the wall is nearest
     there; |du/ds| there is at least that along any other ray at every s, checked numerically in
     tests/study/test_paper_duct.py against the diagonal), so for c and s on one ray the drop
     |u(c) - u(s)| is largest and the stable band the narrowest: the conservative choice;
  3. near the centre the profile is nearly axisymmetric, so the choice matters only near the walls.
`angle` (radians from the y axis, pi/4 = the diagonal towards a corner) gives the other rays for
comparison; the cap then is the farthest a member centre can go along that ray.
"""
import math

import numpy as np

# Truncation of the series: the first `TERMS` odd wave numbers i = 1, 3, ..., 2*TERMS - 1 at most.
# Written as the plane parabola (a^2 - y^2)/2 plus a correction whose terms decay like
# exp(i pi (|z| - b) / 2a), the series converges exponentially away from the z faces, so far fewer
# terms are used there (see _terms_needed); on the z faces the correction converges like 1/i^3
# (error of u about 1e-7 u_max with 2000 terms), irrelevant to the map (which lives at z = 0).
TERMS = 2000
_CHUNK = 2048  # points per block of the term sum (2048 x 2000 doubles: 33 MB)


def _terms_needed(z_max_abs, a, b, terms):
    """Odd terms for the correction to decay below 1e-18 of its first term at |z| <= z_max_abs."""
    gap = b - z_max_abs
    if gap <= 0:
        return terms
    i_needed = 18 * math.log(10) * 2 * a / (math.pi * gap)
    return max(4, min(terms, int(i_needed / 2) + 2))


def duct_velocity(y, z, G, mu, width_y, width_z, terms=TERMS):
    """Exact axial velocity [m/s] of fully developed flow in a width_y x width_z duct at (y, z)
    measured from the centreline [m], for G = -dp/dx [Pa/m] and dynamic viscosity mu [Pa s].

    physics.md section 2 with a = width_y/2, b = width_z/2:
      u = (16 a^2 G / (mu pi^3)) sum_{i odd} (-1)^((i-1)/2) [1 - cosh(i pi z/2a)/cosh(i pi b/2a)]
          cos(i pi y/2a) / i^3,
    evaluated as G (a^2 - y^2) / (2 mu) (the sum of the '1' terms in closed form) minus the
    cosh-ratio terms, each ratio in the overflow-free form
    exp(i pi (|z|-b)/2a) (1 + exp(-i pi |z|/a)) / (1 + exp(-i pi b/a)). Zero outside the duct."""
    y = np.asarray(y, dtype=float)
    z = np.asarray(z, dtype=float)
    y, z = np.broadcast_arrays(y, z)
    a, b = 0.5 * width_y, 0.5 * width_z
    flat_y, flat_z = y.ravel(), np.abs(z).ravel()
    inside = (np.abs(flat_y) <= a) & (flat_z <= b)
    u = np.zeros(flat_y.shape)
    # Points in order of |z|, in chunks (bounded memory), each with the terms its largest |z| needs.
    order = np.argsort(np.where(inside, flat_z, -1.0), kind="stable")
    order = order[inside[order]]
    for start in range(0, order.size, _CHUNK):
        idx = order[start:start + _CHUNK]
        yy, zz = flat_y[idx][:, None], flat_z[idx][:, None]
        n = _terms_needed(float(zz.max()), a, b, terms)
        i = 2.0 * np.arange(n) + 1.0  # odd wave numbers
        sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
        k = i * math.pi / (2 * a)
        ratio = np.exp(k * (zz - b)) * (1 + np.exp(-2 * k * zz)) / (1 + np.exp(-2 * k * b))
        correction = np.sum(sign * ratio * np.cos(k * yy) / i ** 3, axis=-1)
        u[idx] = G / mu * (0.5 * (a * a - yy[:, 0] ** 2) - 16 * a * a / math.pi ** 3 * correction)
    return u.reshape(y.shape)


def duct_mean_velocity(G, mu, width_y, width_z, terms=TERMS):
    """Mean velocity Q / (width_y width_z) [m/s] (physics.md: Q = (4 b a^3 G / 3 mu)
    [1 - (192 a / (pi^5 b)) sum_{i odd} tanh(i pi b / 2a) / i^5])."""
    a, b = 0.5 * width_y, 0.5 * width_z
    i = 2.0 * np.arange(terms) + 1.0
    s = np.sum(np.tanh(i * math.pi * b / (2 * a)) / i ** 5)
    q = 4 * b * a ** 3 * G / (3 * mu) * (1 - 192 * a / (math.pi ** 5 * b) * s)
    return q / (4 * a * b)


def duct_max_velocity(G, mu, width_y, width_z, terms=TERMS):
    """Centreline (largest) velocity [m/s]."""
    return float(duct_velocity(0.0, 0.0, G, mu, width_y, width_z, terms))


def reynolds_number(G, mu, rho, width_y, width_z=None, length=None):
    """Re = u_mean L / nu with nu = mu / rho; L defaults to width_y (the side of a square duct)."""
    width_z = width_y if width_z is None else width_z
    length = width_y if length is None else length
    return duct_mean_velocity(G, mu, width_y, width_z) * length * rho / mu


def equivalent_radius(r1, r2):
    """r_e = r1 r2 / (r1 + r2) of two contacting particles [m]."""
    return r1 * r2 / (r1 + r2)


def critical_velocity_difference(gamma, mu, r1, r2=None):
    """dU_crit = gamma r_e / (mu d_s) [m/s], the |dU| at which Eq. 27 gives R_F = 1
    (gamma [J/m^2], radii [m]; r2 defaults to r1)."""
    r2 = r1 if r2 is None else r2
    return gamma * equivalent_radius(r1, r2) / (mu * 2 * min(r1, r2))


def force_ratio(delta_u, gamma, mu, r1, r2=None):
    """Eq. 27: R_F = mu d_s |dU| / (gamma r_e), d_s = 2 min(r1, r2)."""
    r2 = r1 if r2 is None else r2
    return mu * 2 * min(r1, r2) * np.abs(delta_u) / (gamma * equivalent_radius(r1, r2))


def ray_velocity(s, G, mu, width_y, width_z, angle=0.0):
    """u at distance s [m] from the centreline along the ray at `angle` from the y axis
    (0: the mid-plane z = 0 towards the y face, the map's profile; pi/4: the diagonal)."""
    s = np.asarray(s, dtype=float)
    return duct_velocity(s * math.cos(angle), s * math.sin(angle), G, mu, width_y, width_z)


def member_distance_cap(width_y, width_z, radius, angle=0.0):
    """Largest distance from the centreline a member centre can have along the ray: W/2 - r on
    the mid-plane line of a square duct."""
    c, s = abs(math.cos(angle)), abs(math.sin(angle))
    caps = []
    if c > 1e-12:
        caps.append((0.5 * width_y - radius) / c)
    if s > 1e-12:
        caps.append((0.5 * width_z - radius) / s)
    return min(caps)


def _bisect(f, lo, hi, iterations=80):
    """Vectorised bisection for f(lo) <= 0 <= f(hi), f increasing between (arrays)."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        neg = f(mid) <= 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi)


def stable_limits(c, G, mu, gamma, width_y, width_z, radius, angle=0.0):
    """(s_lo, s_up): the lower and upper limits [m] of the stable band for agglomerate centres at
    distances c [m] (array) from the centreline. Equal particles of `radius` (d_s = 2r,
    r_e = r/2). c is clipped to [0, cap] with cap = member_distance_cap (the map's domain)."""
    cap = member_distance_cap(width_y, width_z, radius, angle)
    c = np.clip(np.atleast_1d(np.asarray(c, dtype=float)), 0.0, cap)
    du = critical_velocity_difference(gamma, mu, radius)

    def u(s):
        return ray_velocity(s, G, mu, width_y, width_z, angle)

    uc = u(c)
    # Upper: u(c) - u(s) rises from 0 at s = c; the root of u(c) - u(s) - du in [c, cap].
    capped = uc - u(np.full_like(c, cap)) <= du
    s_up = _bisect(lambda s: uc - u(s) - du, c, np.full_like(c, cap))
    s_up = np.where(capped, cap, s_up)
    # Lower: u(s) - u(c) falls to 0 at s = c; the root of du - (u(s) - u(c)) in [0, c].
    at_centre = u(np.zeros_like(c)) - uc <= du
    s_lo = _bisect(lambda s: du - (u(s) - uc), np.zeros_like(c), c)
    s_lo = np.where(at_centre, 0.0, s_lo)
    return s_lo, s_up


def upper_limit(c, G, mu, gamma, width_y, width_z, radius, angle=0.0):
    """s_up(c) [m] (see stable_limits)."""
    return stable_limits(c, G, mu, gamma, width_y, width_z, radius, angle)[1]


def lower_limit(c, G, mu, gamma, width_y, width_z, radius, angle=0.0):
    """s_lo(c) [m] (see stable_limits)."""
    return stable_limits(c, G, mu, gamma, width_y, width_z, radius, angle)[0]


def limit_curves(G, mu, gamma, width_y, width_z, radius, points=301, angle=0.0):
    """(c, s_lo, s_up) over the map's domain c in [0, cap], for plotting."""
    cap = member_distance_cap(width_y, width_z, radius, angle)
    c = np.linspace(0.0, cap, points)
    s_lo, s_up = stable_limits(c, G, mu, gamma, width_y, width_z, radius, angle)
    return c, s_lo, s_up


def classify_members(c, s, G, mu, gamma, width_y, width_z, radius):
    """For map points (c, s) [m] (agglomerate centre and member distances): boolean arrays
    (above, below, beyond): above the upper limit, below the lower one, and centres beyond the
    map's domain (c > W/2 - r, possible in the corners; neither above nor below then)."""
    c = np.atleast_1d(np.asarray(c, dtype=float))
    s = np.atleast_1d(np.asarray(s, dtype=float))
    cap = member_distance_cap(width_y, width_z, radius)
    beyond = c > cap
    if c.size == 0:
        return beyond, beyond.copy(), beyond.copy()
    s_lo, s_up = stable_limits(c, G, mu, gamma, width_y, width_z, radius)
    above = ~beyond & (s > s_up)
    below = ~beyond & (s < s_lo)
    return above, below, beyond
