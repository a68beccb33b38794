"""Reference (slow, clear) implementation of the wheel–roller contact, to check the hot path.

It shares with the hot path only the profile tables (as scipy ``PPoly`` splines) and Polach's
law; everything else is written again with numpy vectors and scipy: the rotation
(``scipy.spatial.transform.Rotation``), the contact search (for every wheel slice u the exact
minimum of the radial gap over the wheel circle by root finding, then the local minima of that
envelope over u by root finding on its derivative), Hertz (``ellipk``/``ellipe`` and a root
search for the load that gives the penetration) and Kalker (``numpy.interp``).

The flange zone (:mod:`.zone`, :mod:`.strips`) is written again as well: the point contacts
weighted by 1 - lambda(s), and every strip of the fixed grid in the zone whose exact envelope gap
is negative, with Hertz from :func:`.hertz.hertz_from_load` and the strip's tangential force by
quadrature of Kalker's simplified theory along the strip, min(c (alpha - x), mu p(x)), instead of
the closed form.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PPoly
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from .hertz import hertz_from_load
from .kalker import kalker_coefficients
from .layout import (
    I_DAMP,
    I_ESTAR,
    I_FA,
    I_FB,
    I_G,
    I_KA,
    I_KS,
    I_MU0,
    I_RC,
    I_RH,
    I_RN,
    I_RY0,
    I_SIGMA,
    I_VMIN,
    I_WH,
    I_WN,
    I_WY0,
    I_XC,
    I_YC,
    I_YTAPE,
    I_ZC,
    NCONT,
)
from .normal import DAMPING_RAMP
from .polach import falling_friction, polach_forces
from .strips import EDGE, KAPPA3, NX_SPIN
from .tangential import I_TKF, I_TLAW
from .wheel_roller import WheelRollerPair
from .zone import I_ZH, I_ZS0, I_ZS1, N_PARAMS_ZONE


def _ppoly(y0, h, n, table):
    return PPoly(np.ascontiguousarray(table[:, ::-1].T), y0 + h * np.arange(n + 1), extrapolate=True)


class ReferenceContact:
    """Clear implementation of :func:`~cdso_twin.contact.wheel_roller.wheel_roller_kernel`."""

    def __init__(self, pair: WheelRollerPair, scan_step: float | None = None):
        P = pair.params
        self.pair = pair
        self.rail = P[I_RC] == 0.0
        self.Rc = P[I_RC]
        self.axis = np.array([P[I_XC], 0.0, P[I_ZC]])
        self.yc = P[I_YC]
        self.r = _ppoly(P[I_WY0], P[I_WH], int(P[I_WN]), pair.wheel_table)
        self.f = _ppoly(P[I_RY0], P[I_RH], int(P[I_RN]), pair.roller_table)
        self.r1, self.r2 = self.r.derivative(1), self.r.derivative(2)
        self.f1, self.f2 = self.f.derivative(1), self.f.derivative(2)
        self.u_range = (P[I_WY0], P[I_WY0] + P[I_WN] * P[I_WH])
        self.y_range = (P[I_RY0], P[I_RY0] + P[I_RN] * P[I_RH])
        # the contact *definition* is shared with the hot path: local minima of the gap envelope
        # on the slices u = u0 + k * scan_step (shallower dips between slices are not contacts)
        self.scan_step = pair.scan_step if scan_step is None else scan_step
        self.P = P

    # ---- geometry ---------------------------------------------------------------------------
    def point(self, R, p, u, th):
        r = float(self.r(u))
        return p + R @ np.array([r * math.sin(th), u, -r * math.cos(th)])

    def gap(self, X):
        """Radial gap (m) of a point X to the roller (rail) surface; +inf outside the profile."""
        yp = X[1] - self.yc
        if not self.y_range[0] <= yp <= self.y_range[1]:
            return math.inf
        if self.rail:
            return X[2] - self.axis[2] - float(self.f(yp))
        d = X - self.axis
        return math.hypot(d[0], d[2]) - (self.Rc + float(self.f(yp)))

    def gap_gradient(self, X):
        yp = X[1] - self.yc
        if self.rail:
            return np.array([0.0, -float(self.f1(yp)), 1.0])
        d = X - self.axis
        D = math.hypot(d[0], d[2])
        return np.array([d[0] / D, -float(self.f1(yp)), d[2] / D])

    def dgap(self, R, p, u, th):
        """Partial derivatives of the gap with respect to u and theta."""
        r, r1 = float(self.r(u)), float(self.r1(u))
        s, c = math.sin(th), math.cos(th)
        X = p + R @ np.array([r * s, u, -r * c])
        grad = self.gap_gradient(X)
        return grad @ (R @ np.array([r1 * s, 1.0, -r1 * c])), grad @ (R @ np.array([r * c, 0.0, r * s]))

    def theta_star(self, R, p, u):
        """Angle of the wheel-circle point nearest to the roller (root of d gap / d theta)."""
        c = p + R[:, 1] * u
        w = np.array([0.0, 0.0, -1.0]) if self.rail else self.axis - c
        wb = R.T @ w
        th0 = math.atan2(wb[0], -wb[2])
        fun = lambda th: self.dgap(R, p, u, th)[1]
        return brentq(fun, th0 - 0.5, th0 + 0.5, xtol=1e-15, rtol=1e-15, maxiter=200)

    def _inside(self, R, p, u):
        try:
            return math.isfinite(self.envelope(R, p, u)[0])
        except ValueError:
            return False

    def envelope(self, R, p, u):
        th = self.theta_star(R, p, u)
        return self.gap(self.point(R, p, u, th)), th

    def contacts(self, pos, rotvec):
        """Contact points with negative gap, deepest first, at most NCONT: list of dicts."""
        R = Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()
        p = np.asarray(pos, float)
        n = int(round((self.u_range[1] - self.u_range[0]) / self.scan_step))
        us = self.u_range[0] + self.scan_step * np.arange(n + 1)
        gs = []
        for u in us:
            try:
                gs.append(self.envelope(R, p, u)[0])
            except ValueError:
                gs.append(math.inf)
        gs = np.array(gs)
        found = []
        for i in range(1, len(us) - 1):
            if gs[i] <= gs[i - 1] and gs[i] <= gs[i + 1] and gs[i] < 1e-3:
                dG = lambda u: self.dgap(R, p, u, self.theta_star(R, p, u))[0]
                # locate the minimum finely between the neighbours, then bracket the stationary
                # point on the side where d(gap)/du changes sign
                xs = np.linspace(us[i - 1], us[i + 1], 81)
                ge = []
                for x in xs:
                    try:
                        ge.append(self.envelope(R, p, x)[0])
                    except ValueError:
                        ge.append(math.inf)
                k = int(np.clip(np.argmin(ge), 1, len(xs) - 2))
                d_mid = dG(xs[k])
                lo, hi = (xs[k], xs[k + 1]) if d_mid < 0.0 else (xs[k - 1], xs[k])
                while not self._inside(R, p, lo):      # near the cut of the head
                    lo = 0.5 * (lo + hi)
                while not self._inside(R, p, hi):
                    hi = 0.5 * (lo + hi)
                try:
                    u = brentq(dG, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
                except ValueError:
                    continue
                g, th = self.envelope(R, p, u)
                if g < 0.0 and all(abs(u - f[0]) > 1e-7 for f in found):
                    found.append((u, th, g))
        found.sort(key=lambda c: c[2])
        return [self._geometry(R, p, u, th) for u, th, _ in found[:NCONT]]

    def _geometry(self, R, p, u, th):
        r, r1, r2 = float(self.r(u)), float(self.r1(u)), float(self.r2(u))
        Xw = self.point(R, p, u, th)
        yp = Xw[1] - self.yc
        f, f1, f2 = float(self.f(yp)), float(self.f1(yp)), float(self.f2(yp))
        q = math.hypot(1.0, f1)
        if self.rail:
            n = np.array([0.0, -f1, 1.0]) / q
            Xr = np.array([Xw[0], Xw[1], self.axis[2] + f])
            kr1 = 0.0
        else:
            d = Xw - self.axis
            d[1] = 0.0
            radial = d / np.linalg.norm(d)
            rho = self.Rc + f
            n = (radial + np.array([0.0, -f1, 0.0])) / q
            Xr = self.axis + rho * radial
            Xr[1] = Xw[1]
            kr1 = 1.0 / (rho * q)
        g = self.gap(Xw)
        qw = math.hypot(1.0, r1)
        A = 0.5 * (1.0 / (r * qw) + kr1)
        B = max(0.5 * (-r2 / qw ** 3 - f2 / q ** 3), 1e-3 * A)
        return dict(u=u, theta=th, X=0.5 * (Xw + Xr), n=n, gap=g, delta=-g / q, A=A, B=B,
                    rolling_radius=r, contact_angle=self.P[0] * math.atan(f1))

    # ---- forces -------------------------------------------------------------------------------
    def normal_load(self, delta, A, B):
        Es = self.P[I_ESTAR]
        if delta <= 0.0:
            return 0.0, 0.0, 0.0
        N1 = 1e5
        d1 = hertz_from_load(N1, A, B, Es).delta
        N0 = N1 * (delta / d1) ** 1.5
        N = brentq(lambda N: hertz_from_load(N, A, B, Es).delta - delta, 0.5 * N0, 2.0 * N0,
                   xtol=1e-300, rtol=1e-15)
        h = hertz_from_load(N, A, B, Es)
        return N, h.a, h.b

    def zone_weight(self, u):
        """lambda of the flange zone at the wheel's lateral coordinate u (0 without a zone)."""
        P = self.P
        if P.shape[0] < N_PARAMS_ZONE or P[I_ZH] <= 0.0:
            return 0.0
        s = P[I_SIGMA] * u - P[I_YTAPE]
        x = min(max((P[I_ZS0] - s) / (P[I_ZS0] - P[I_ZS1]), 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)

    def _kinematics(self, X, n, p, v, w, omega_r):
        """(rel, t1, t2, V, xi, eta, phi, mu, rolling direction) at the contact point X with normal n."""
        P = self.P
        ey = np.array([0.0, 1.0, 0.0])
        t1 = np.cross(ey, n)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        v_w = v + np.cross(w, X - p)
        om = 0.0 if self.rail else omega_r
        v_r = np.cross(om * ey, X - self.axis)
        rel = v_w - v_r
        V = max(abs((v - v_r) @ t1), P[I_VMIN])
        xi, eta = rel @ t1 / V, rel @ t2 / V
        phi = (w - om * ey) @ n / V
        mu = falling_friction(P[I_MU0], P[I_FA], P[I_FB], math.hypot(rel @ t1, rel @ t2))
        rdir = 1.0 if (v - v_r) @ t1 >= 0.0 else -1.0
        return rel, t1, t2, V, xi, eta, phi, mu, rdir

    @staticmethod
    def _spin_march(rate, cr, k3, a, g0):
        """FASTSIM's march along a strip of the rigid slip's part k3 x (the spin's), the deviation
        from the strip's closed form integrated by the trapezoid rule in the cosine angle (the
        nodes of :func:`.fastsim.strip_tables`)."""
        th = np.arange(NX_SPIN + 1) * math.pi / NX_SPIN
        x = a * np.cos(th)
        wx = np.sin(th) * math.pi / NX_SPIN
        unit = rate / cr if cr > 0.0 else np.zeros(2)
        p = np.zeros(2)
        dev = np.zeros(2)
        for j in range(1, NX_SPIN + 1):
            p = p + np.array([rate[0], rate[1] + k3 * 0.5 * (x[j - 1] + x[j])]) * (x[j - 1] - x[j])
            bound = g0 * math.sin(th[j]) ** 2
            norm = float(np.linalg.norm(p))
            if norm > bound:
                p = p * (bound / norm)
            dev = dev + wx[j] * (p - min(cr * (a - x[j]), bound) * unit)
        return a * dev

    def strips(self, pos, rotvec, vel, omega_body, omega_r):
        """The flange zone's strips in contact: list of dicts (u, X, n, delta, lam, N, T1, T2, F)."""
        from scipy.integrate import quad

        P = self.P
        if P.shape[0] < N_PARAMS_ZONE or P[I_ZH] <= 0.0:
            return []
        R = Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()
        p = np.asarray(pos, float)
        v = np.asarray(vel, float)
        w = R @ np.asarray(omega_body, float)
        h = P[I_ZH]
        kf = 0.5 * (P[I_KA] + P[I_KS]) if P[I_TLAW] == 0.0 else P[I_TKF]
        out = []
        for j in range(int((self.u_range[1] - self.u_range[0]) / h) + 1):
            u = self.u_range[0] + j * h
            lam = self.zone_weight(u)
            if lam <= 0.0:
                continue
            try:
                g, th = self.envelope(R, p, u)
            except ValueError:
                continue
            if not g < 0.0:
                continue
            c = self._geometry(R, p, u, th)
            delta, A, B, n, X = c["delta"], c["A"], c["B"], c["n"], c["X"]
            yp = X[1] - self.yc
            e = min(yp - self.y_range[0], self.y_range[1] - yp) / EDGE
            if e <= 0.0:
                continue
            lam *= 1.0 if e >= 1.0 else e * e * (3.0 - 2.0 * e)
            Nh, a, b = self.normal_load(delta, A, B)
            cN = 0.75 * Nh / delta ** 1.5 * math.sqrt(B)
            ds = h / math.sqrt(1.0 - n[1] ** 2)
            rel, t1, t2, V, xi, eta, phi, mu, rdir = self._kinematics(X, n, p, v, w, omega_r)
            x = min(max(delta / DAMPING_RAMP, 0.0), 1.0)
            damp = P[I_DAMP] * math.sqrt(B) * ds / (math.pi * math.sqrt(delta)) * x * x * (3.0 - 2.0 * x)
            N = cN * delta * ds - damp * (rel @ n)
            if N <= 0.0:
                continue
            C11, C22, C23, _ = kalker_coefficients(a / b, self.pair.nu)
            kappa = 3.0 * math.pi / 8.0 * math.sqrt(delta / B) / b
            L1 = kappa * 8.0 * a / (3.0 * P[I_G] * kf * C11)
            L2 = kappa * 8.0 * a / (3.0 * P[I_G] * kf * C22)
            if rdir < 0.0:                               # rolling in -x: the mirror image
                xi, phi = -xi, -phi
            rate = np.array([xi / L1, eta / L2])
            cr = float(np.linalg.norm(rate))
            pmax = 0.75 * N / (a * ds)                   # the strip's parabolic peak pressure
            fv = np.zeros(2)
            if cr > 0.0:
                xs = cr * a / (mu * pmax) - a            # where the adhesion meets the bound
                def traction(xx, cr=cr, a=a, bound=mu * pmax):
                    return min(cr * (a - xx), bound * (1.0 - xx * xx / (a * a)))

                f = quad(traction, -a, a, points=[xs] if -a < xs < a else None, epsabs=0.0, epsrel=1e-12,
                         limit=200)[0]
                fv = f * rate / cr
            if phi != 0.0:                               # the spin's part along the strip, marched
                L3 = (KAPPA3 * math.sqrt(delta / B) / b * math.pi * a * a
                      / (4.0 * P[I_G] * kf * math.sqrt(a * b) * C23))
                fv = fv + self._spin_march(rate, cr, phi / L3, a, mu * pmax)
            if rdir < 0.0:
                fv[0] = -fv[0]
            N, T = lam * N, -fv * ds * lam               # the whole strip, carried by its share
            F = N * n + T[0] * t1 + T[1] * t2
            out.append(dict(u=u, X=X, n=n, delta=delta, lam=lam, N=N, T1=T[0], T2=T[1], F=F,
                            contact_angle=c["contact_angle"]))
        return out

    def forces(self, pos, rotvec, vel, omega_body, omega_r):
        """(7,) generalized forces and the list of contact dicts with forces added (points; the
        flange zone's strips, with their forces, follow as dicts with ``strip`` = True)."""
        P = self.P
        R = Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()
        p = np.asarray(pos, float)
        v = np.asarray(vel, float)
        w = R @ np.asarray(omega_body, float)
        ey = np.array([0.0, 1.0, 0.0])
        F_tot = np.zeros(3)
        M_tot = np.zeros(3)
        T_roller = 0.0
        cts = [c for c in self.contacts(pos, rotvec) if self.zone_weight(c["u"]) < 1.0]
        for c in cts:
            n, X = c["n"], c["X"]
            lam = self.zone_weight(c["u"])
            Ne, a, b = self.normal_load(c["delta"], c["A"], c["B"])
            rel, t1, t2, V, xi, eta, phi, mu, rdir = self._kinematics(X, n, p, v, w, omega_r)
            x = min(max(c["delta"] / DAMPING_RAMP, 0.0), 1.0)      # damping faded in (smoothstep)
            N = max(Ne - P[I_DAMP] * x * x * (3.0 - 2.0 * x) * (rel @ n), 0.0)
            C11, C22, C23, _ = kalker_coefficients(a / b, self.pair.nu)
            # Polach's spin term, mirrored when rolling in -x
            Fx, Fy = polach_forces.py_func(xi, eta, phi if rdir > 0.0 else -phi, N, mu, P[I_G], a, b, C11, C22,
                                           C23, P[I_KA], P[I_KS])
            if lam > 0.0:
                N, Fx, Fy = N * (1.0 - lam), Fx * (1.0 - lam), Fy * (1.0 - lam)
            F = N * n - Fx * t1 - Fy * t2
            F_tot += F
            M_tot += np.cross(X - p, F)
            if not self.rail:
                T_roller += ey @ np.cross(X - self.axis, -F)
            c.update(N=N, a=a, b=b, xi=xi, eta=eta, phi=phi, mu=mu, T_long=-Fx, T_lat=-Fy)
        strips = self.strips(pos, rotvec, vel, omega_body, omega_r)
        for c in strips:
            F, X = c["F"], c["X"]
            F_tot += F
            M_tot += np.cross(X - p, F)
            if not self.rail:
                T_roller += ey @ np.cross(X - self.axis, -F)
            c["strip"] = True
        return np.concatenate([F_tot, R.T @ M_tot, [T_roller]]), cts + strips
