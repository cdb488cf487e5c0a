#!/usr/bin/python3
"""Tests of tools/paper_duct.py: the rectangular-duct series, the Reynolds number, Eq. 27's force
ratio and the limit curves of the stable aggregation map (Wang et al. 2023, section 4.1).

  /usr/bin/python3 tests/study/test_paper_duct.py [--build DIR]   (DIR unused; runs in < 1 s)

The duct of the paper's cases as set up here: W = 58 um square (the fluid cross-section of the
200 x 58 x 58 um box), mu = 1e-3 Pa s (nu = 1e-6 m^2/s, rho = 1000 kg/m^3), d = 5 um.
"""
import argparse
import math
import os
import sys
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import paper_duct as pd  # noqa: E402

W = 58e-6
MU = 1e-3
RHO = 1000.0
R = 2.5e-6
UM = 1e-6


def eq24(y, z, G, mu, lh, lw, terms=100):
    """The paper's Eq. 24 as printed (from the wall: 0 <= y <= L_h, 0 <= z <= L_w), an independent
    writing of the same solution (100 terms: sinh(beta L_w) overflows beyond about 110)."""
    s = 0.0
    for m in range(1, terms + 1):
        b = (2 * m - 1) * math.pi / lh
        s += math.sin(b * y) / (2 * m - 1) ** 3 * (math.sinh(b * z) + math.sinh(b * (lw - z))) / math.sinh(b * lw)
    return G / (2 * mu) * y * (lh - y) - 4 * lh ** 2 * G / (mu * math.pi ** 3) * s


class DuctSeries(unittest.TestCase):
    def test_square_duct_constants(self):
        # physics.md: square duct of full width W, u_max = 0.0736714 G W^2/mu and
        # u_mean = 0.0351443 G W^2/mu; the brief asks 4 digits (0.07367, 0.035144): 1e-5 relative
        # is two digits tighter and still far above the series' truncation error (< 1e-9).
        u_max = pd.duct_max_velocity(1.0, 1.0, 1.0, 1.0)
        u_mean = pd.duct_mean_velocity(1.0, 1.0, 1.0, 1.0)
        self.assertAlmostEqual(u_max / 0.0736714, 1.0, delta=1e-5)
        self.assertAlmostEqual(u_mean / 0.0351443, 1.0, delta=1e-5)
        self.assertAlmostEqual(round(u_max, 5), 0.07367)
        self.assertAlmostEqual(round(u_mean, 6), 0.035144)
        # Dimensional: G = 10 MPa/m, W = 58 um: u_max = 0.0736714 * 1e7 * (58e-6)^2 / 1e-3 = 2.47831 m/s.
        self.assertAlmostEqual(pd.duct_max_velocity(1e7, MU, W, W), 2.47831, delta=2e-5)

    def test_rectangular_duct_table(self):
        # physics.md table, b/a = 2 (a = half-width in y, b in z): Q mu/(G a^4) = 1.829453,
        # u_max mu/(G a^2) = 0.455487 (6 digits given: 1e-6 relative).
        a, b = 0.5, 1.0
        q = pd.duct_mean_velocity(1.0, 1.0, 2 * a, 2 * b) * 4 * a * b
        self.assertAlmostEqual(q / a ** 4 / 1.829453, 1.0, delta=1e-6)
        self.assertAlmostEqual(pd.duct_max_velocity(1.0, 1.0, 2 * a, 2 * b) / a ** 2 / 0.455487, 1.0, delta=1e-6)

    def test_velocity_field_matches_mean_and_eq24(self):
        # The midpoint rule over a 400 x 400 grid of the field integrates to the series' Q
        # (midpoint error ~ (W/400)^2 relative, about 1e-5 for this smooth field).
        n = 400
        y = (np.arange(n) + 0.5) / n * W - W / 2
        yy, zz = np.meshgrid(y, y)
        mean = pd.duct_velocity(yy, zz, 1e7, MU, W, W).mean()
        self.assertAlmostEqual(mean / pd.duct_mean_velocity(1e7, MU, W, W), 1.0, delta=3e-5)
        # The paper's Eq. 24 (from the wall) at points off the axes: 1e-9 relative (both series
        # converge exponentially there).
        for y0, z0 in ((39e-6, 29e-6), (39e-6, 10e-6), (5e-6, 50e-6), (50e-6, 45e-6)):
            ref = eq24(y0, z0, 1e7, MU, W, W)
            got = float(pd.duct_velocity(y0 - W / 2, z0 - W / 2, 1e7, MU, W, W))
            self.assertAlmostEqual(got / ref, 1.0, delta=1e-9, msg=(y0, z0))
        # No slip on the faces and zero outside.
        self.assertLess(abs(float(pd.duct_velocity(W / 2, 0.0, 1e7, MU, W, W))), 1e-9)
        self.assertLess(abs(float(pd.duct_velocity(0.0, W / 2, 1e7, MU, W, W))), 1e-6)
        self.assertEqual(float(pd.duct_velocity(W, 0.0, 1e7, MU, W, W)), 0.0)

    def test_reynolds_number(self):
        # By hand: u_mean = 0.0351443 * G W^2 / mu = 0.0351443 * 1e6 * 3.364e-9 / 1e-3
        #   = 0.118225 m/s for G = 1 MPa/m; Re = u_mean W / nu = 0.118225 * 58e-6 / 1e-6 = 6.857.
        # The paper quotes Re = 6.75 for case 1 (1 MPa/m): 1.6 % lower, the mean of a W = 57.7 um
        # duct; Re is linear in G: 7.4 and 15 MPa/m give 50.7 and 102.9 (paper: 50, 101).
        re = pd.reynolds_number(1e6, MU, RHO, W)
        self.assertAlmostEqual(re, 6.857, delta=5e-4)
        self.assertAlmostEqual(pd.reynolds_number(15e6, MU, RHO, W) / re, 15.0, delta=1e-12)


class ForceRatio(unittest.TestCase):
    # gamma = 3 mJ/m^2, G = 10 MPa/m, W = 58 um, equal particles r = 2.5 um:
    #   d_s = 5 um, r_e = r r / (r + r) = 1.25 um,
    #   dU_crit = gamma r_e / (mu d_s) = 3e-3 * 1.25e-6 / (1e-3 * 5e-6) = 0.75 m/s,
    #   R_F = mu d_s |dU| / (gamma r_e) = 5e-9 |dU| / 3.75e-9 = |dU| / 0.75.
    # Mid-plane velocities from the series (printed by paper_duct.ray_velocity, m/s):
    #   u(0) = 2.478304 (= 0.0736714 * 1e7 * 58e-6^2 / 1e-3, the closed form), u(10 um) = 2.222885,
    #   u(20 um) = 1.391973, u(24 um) = 0.860171 (the first three also by Eq. 24 above).
    U = {0: 2.478304, 10: 2.222885, 20: 1.391973, 24: 0.860171}
    G, GAMMA = 1e7, 3e-3

    def test_series_values_used_by_hand(self):
        for s_um, u in self.U.items():
            self.assertAlmostEqual(float(pd.ray_velocity(s_um * UM, self.G, MU, W, W)), u, delta=1e-6)

    def test_three_points_by_hand(self):
        self.assertAlmostEqual(pd.critical_velocity_difference(self.GAMMA, MU, R), 0.75, delta=1e-12)
        # 1. c = 0, s = 10 um: dU = 2.478304 - 2.222885 = 0.255419 m/s, R_F = 0.255419 / 0.75 = 0.340559
        #    (stable).
        # 2. c = 10 um, s = 20 um: dU = 2.222885 - 1.391973 = 0.830912 m/s, R_F = 0.830912 / 0.75
        #    = 1.107883 (torn away: above the upper limit).
        # 3. c = 20 um, s = 24 um: dU = 1.391973 - 0.860171 = 0.531802 m/s, R_F = 0.531802 / 0.75
        #    = 0.709069 (stable).
        # Tolerance 2e-6: the velocities above are rounded to 1e-6 m/s, 1.3e-6 in R_F.
        for (c, s), by_hand in (((0, 10), 0.340559), ((10, 20), 1.107883), ((20, 24), 0.709069)):
            du = pd.ray_velocity(c * UM, self.G, MU, W, W) - pd.ray_velocity(s * UM, self.G, MU, W, W)
            self.assertAlmostEqual(float(pd.force_ratio(du, self.GAMMA, MU, R)), by_hand, delta=2e-6, msg=(c, s))
        # Point 2 and 1 as the map classifies them.
        above, below, beyond = pd.classify_members([10 * UM, 0.0], [20 * UM, 10 * UM], self.G, MU, self.GAMMA,
                                                   W, W, R)
        self.assertEqual(list(above), [True, False])
        self.assertFalse(below.any() or beyond.any())

    def test_unequal_pair(self):
        # r1 = 2.5 um, r2 = 5 um: r_e = 12.5 / 7.5 = 1.666667 um, d_s = 5 um;
        # dU = 1 m/s: R_F = 1e-3 * 5e-6 * 1 / (3e-3 * 1.666667e-6) = 5e-9 / 5e-9 = 1.
        self.assertAlmostEqual(float(pd.force_ratio(1.0, 3e-3, MU, 2.5e-6, 5e-6)), 1.0, delta=1e-12)


class StableLimits(unittest.TestCase):
    def check_limits(self, G, gamma):
        cap = W / 2 - R
        c = np.linspace(0.0, cap, 97)
        s_lo, s_up = pd.stable_limits(c, G, MU, gamma, W, W, R)
        u = lambda s: pd.ray_velocity(s, G, MU, W, W)  # noqa: E731
        rf = lambda a, b: pd.force_ratio(u(a) - u(b), gamma, MU, R)  # noqa: E731
        self.assertTrue(np.all(s_lo <= c + 1e-15) and np.all(s_up >= c - 1e-15))
        capped = s_up >= cap
        zero = s_lo <= 0.0
        # Where a limit is a root it satisfies R_F = 1 (bisection to 2^-80 of W/2: 1e-6 is the
        # brief's bound, far above the root's error).
        if (~capped).any():
            np.testing.assert_allclose(rf(c[~capped], s_up[~capped]), 1.0, atol=1e-6)
        if (~zero).any():
            np.testing.assert_allclose(rf(c[~zero], s_lo[~zero]), 1.0, atol=1e-6)
        # Capped: the whole drop to W/2 - r is stable; zero: so is the rise to the centreline.
        self.assertTrue(np.all(rf(c[capped], np.full(capped.sum(), cap)) <= 1.0 + 1e-12))
        self.assertTrue(np.all(rf(c[zero], np.zeros(zero.sum())) <= 1.0 + 1e-12))
        return s_lo, s_up, capped, zero

    def test_limits_solve_rf_one(self):
        for G, gamma in ((1e7, 1e-3), (1e7, 3e-3), (1e7, 30e-3), (1e6, 3e-3), (5e6, 3e-3)):
            with self.subTest(G=G, gamma=gamma):
                self.check_limits(G, gamma)

    def test_band_shape(self):
        # G = 10 MPa/m, gamma = 3 mJ/m^2: from c = 0 the velocity must fall by 0.75 m/s, to
        # 1.728304 m/s, which the values printed above put between 16.8 um (1.729621) and 16.9 um
        # (1.720164): linear interpolation 16.8 + 0.1 * 0.001317 / 0.009457 = 16.814 um.
        s_lo, s_up, capped, zero = self.check_limits(1e7, 3e-3)
        self.assertAlmostEqual(float(pd.upper_limit(0.0, 1e7, MU, 3e-3, W, W, R)[0]) / UM, 16.814, delta=0.005)
        self.assertTrue(capped[-1] and zero[0] and not capped[0])
        # Larger gamma widens the band (Fig. 9); larger G narrows it (Fig. S4).
        c = np.linspace(0, W / 2 - R, 31)
        lo1, up1 = pd.stable_limits(c, 1e7, MU, 1e-3, W, W, R)
        lo30, up30 = pd.stable_limits(c, 1e7, MU, 30e-3, W, W, R)
        self.assertTrue(np.all(up30 >= up1) and np.all(lo30 <= lo1))
        lo_g1, up_g1 = pd.stable_limits(c, 1e6, MU, 3e-3, W, W, R)
        lo10, up10 = pd.stable_limits(c, 1e7, MU, 3e-3, W, W, R)
        self.assertTrue(np.all(up_g1 >= up10) and np.all(lo_g1 <= lo10))
        # gamma = 30 mJ/m^2 (dU_crit 7.5 m/s > u_max 2.48 m/s): everything is stable.
        self.assertTrue(np.all(up30 == W / 2 - R) and np.all(lo30 == 0.0))

    def test_midplane_is_steepest_ray(self):
        # The docstring's reason for the mid-plane profile: along it the velocity falls at least
        # as fast with distance as along the diagonal (and so the band is the narrowest).
        s = np.linspace(0.0, W / 2 - R, 200)
        mid = np.gradient(pd.ray_velocity(s, 1e7, MU, W, W), s)
        diag = np.gradient(pd.ray_velocity(s, 1e7, MU, W, W, math.pi / 4), s)
        self.assertTrue(np.all(mid <= diag + 1e-9))
        self.assertAlmostEqual(pd.member_distance_cap(W, W, R, math.pi / 4), math.sqrt(2) * (W / 2 - R), delta=1e-15)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="build directory (unused)")
    args, rest = ap.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest)


if __name__ == "__main__":
    main()
