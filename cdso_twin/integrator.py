"""The plants' time integration in numba (``[solver] integrator = "numba"``, issue 11).

Exudyn builds the plant (:class:`cdso_twin.rig3d.Rig3DPlant`,
:class:`cdso_twin.rig_reduced.ReducedRigPlant`): its bodies, their masses and inertias, the rig
element with its user functions. With ``integrator = "exudyn"`` Exudyn's implicit solver integrates
it, calling the rig element's numba force and Jacobian functions through Python at every Newton
iteration, and the HIL hook through its pre-step function at every step. With ``integrator =
"numba"`` the same equations are integrated by the generalized-alpha method below, in one numba
call per HIL period: no Python crossing per residual and no per-step overhead of a general
multibody solver. Measured on the nominal test (docs/benchmarks.md, "The 3D plant"; the reduced
plant's row there).

The equations are the ones Exudyn assembles for this model (the masses and inertias are read from
its items, :func:`plant_masses`): every coordinate belongs to the rig element, whose forces F(q, v)
(:func:`cdso_twin.rig3d.rig3d_forces`; on the reduced plant :func:`cdso_twin.rig_reduced.rig_forces`)
carry the contacts, the suspension, gravity, the drives and brakes; the bodies are rigid bodies on
Lie-group rotation-vector nodes (centre of mass at the node, principal axes along the body frame;
the reduced plant has none) and the rollers and the reduced plant's wheelsets 1D masses::

    m x''                 = F_x              (positions, roller coordinates)
    J w' + w x (J w)      = F_w              (body-frame angular velocity w, body-frame torques F_w)

The method (Arnold and Brüls 2007, Algorithm 1, as Exudyn's ``GeneralizedAlpha``; its parameters
alpha_m, alpha_f, beta, gamma from the spectral radius as Exudyn computes them) solves at each step
for the accelerations at its end; the algorithmic accelerations a* carry the alpha weighting. The
rotations are updated on the rotation group (Brüls and Cardona 2010): a body's increment over the
step, Delta = h w_n + h^2 (1/2 - beta) a*_n + h^2 beta a*_n+1 (body frame), composes its rotation,
R_n+1 = R_n exp(Delta); its rotation vector is taken back with |nu| <= pi. Exudyn's default is the
sigma-modified variant of this update (Holzinger, Arnold, Gerstmayr); both are second-order
accurate and they agree within the time-step error (tests/test_integrator.py).

Newton's method is Exudyn's modified Newton with its rules (relative and absolute tolerance on the
residual's L2 norm, against the residual after the predictor; a fresh Jacobian when an iteration
from the third on contracts the error by less than the contractivity, a restart from the predictor
when it grows, full Newton after repeated failures, at most 25 iterations), plus the project's rule
(``jacobian_refresh_steps``: a fresh Jacobian once that many steps needed a second iteration). The
iteration matrix is (Exudyn's scaling by beta h^2)

    S = beta h^2 (beta' M + gamma' G - dF/dDelta - gamma' dF/dv),
    beta' = (1 - alpha_m) / (h^2 beta (1 - alpha_f)),   gamma' = gamma / (h beta),

with G = d(w x J w)/dw and the rig element's Jacobian (:func:`cdso_twin.rig3d.rig3d_jacobian`;
the reduced plant's analytic :func:`cdso_twin.rig_reduced.rig_jacobian`) taken along the
increments: a rotation column is the derivative along T(nu)^-1 T(Delta) e_j, the rotation vector's
change for a unit change of the increment (T the tangent operator of the
rotation vector, w = T(nu) nu'). It is inverted (LAPACK, 65 us for the 66 coordinates) and the
inverse reused while Newton converges: a Newton iteration's solve is then one matrix-vector
product (0.9 us, against 2.8 us for the triangular solves of an LU).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.experimental import structref
from numba.extending import overload

from .rig3d import rig3d_forces, rig3d_jacobian
from .rig_reduced import (
    ELEMENT_ARGS as REDUCED_ELEMENT_ARGS,
    element_forces as reduced_forces,
    rig_jacobian as reduced_jacobian,
)

#: Exudyn's Newton limits (exu.SimulationSettings().timeIntegration.newton: maxIterations,
#: maxModifiedNewtonIterations, maxModifiedNewtonRestartIterations)
MAX_ITERATIONS, MAX_MODIFIED_ITERATIONS, MAX_RESTART_ITERATIONS = 25, 8, 7

# ---- the parameters and counters of GAState (par, cnt) ----------------------------------------------
#: step size, alpha_m, alpha_f, beta, gamma, Newton's relative and absolute tolerance and
#: contractivity, full Newton (1: a Jacobian at every iteration, ``modified_newton = false``)
P_H, P_AM, P_AF, P_BETA, P_GAMMA, P_REL, P_ABS, P_CONTR, P_FULL = range(9)
N_PAR = 9
#: counters: steps, residual evaluations, Jacobians, Newton iterations (all since the state was
#: built), the steps with a second iteration since the last refresh, the refresh rule's n, a
#: Jacobian wanted at the next iteration, the iterations of the last step, why it failed (or 0)
C_STEPS, C_RESIDUALS, C_JACOBIANS, C_ITERATIONS, C_SLOW, C_REFRESH, C_WANT_JAC, C_LAST_ITS, C_FAIL = range(9)
N_CNT = 9
#: why the last step failed (cnt[C_FAIL]): Newton did not converge, or the state or the iteration
#: matrix became NaN or infinite
FAIL_NEWTON, FAIL_NOT_FINITE = 1, 2


# ---- rotations ----------------------------------------------------------------------------------------
@njit(cache=True)
def _quat(rx, ry, rz):
    """The unit quaternion (w, x, y, z) of the rotation vector r."""
    th = math.sqrt(rx * rx + ry * ry + rz * rz)
    if th < 1e-8:
        s = 0.5 - th * th / 48.0
    else:
        s = math.sin(0.5 * th) / th
    return math.cos(0.5 * th), s * rx, s * ry, s * rz


@njit(cache=True)
def compose_rotation_vectors(a, d, out):
    """out = log(exp(a) exp(d)): the rotation vector of R(a) R(d) (d in the frame of R(a), the
    right composition of a Lie-group node's increment), with |out| <= pi."""
    aw, ax, ay, az = _quat(a[0], a[1], a[2])
    dw, dx, dy, dz = _quat(d[0], d[1], d[2])
    w = aw * dw - ax * dx - ay * dy - az * dz
    x = aw * dx + ax * dw + ay * dz - az * dy
    y = aw * dy - ax * dz + ay * dw + az * dx
    z = aw * dz + ax * dy - ay * dx + az * dw
    if w < 0.0:                               # the same rotation, the angle in [0, pi]
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        f = 2.0 / w
    else:
        f = 2.0 * math.atan2(s, w) / s
    out[0], out[1], out[2] = f * x, f * y, f * z


@njit(cache=True)
def tangent_operator(r, T):
    """T (3, 3) of the rotation vector r: the body-frame angular velocity w = T(r) r' of R = exp(r),
    T = I - (1 - cos t) / t^2 [r] + (t - sin t) / t^3 [r]^2, t = |r|."""
    t2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    if t2 < 1e-10:
        c1, c2 = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        t = math.sqrt(t2)
        c1, c2 = (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    K2 = K @ K
    for i in range(3):
        for j in range(3):
            T[i, j] = (1.0 if i == j else 0.0) - c1 * K[i, j] + c2 * K2[i, j]


# ---- the integrator's state ---------------------------------------------------------------------------
@structref.register
class GAStateType(types.StructRef):
    """The numba type of :class:`GAState`."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class GAState(structref.StructRefProxy):
    """The integrator's arrays (:data:`GA_FIELDS`): q, v, a, aalg (n,) the state being solved for
    (the element's n coordinates, the first 6 nb those of nb rigid bodies), q0 ... aalg0 its start of
    step, dlt (nb, 3) the rotation increments, ref (n,) the reference coordinates, mass (n,) the
    masses and principal inertias, S (n, n) the iteration matrix and Sinv its inverse, r, dx work
    vectors, tang (nb, 9) the rotation columns' directions, par (N_PAR,) and cnt (N_CNT,), eargs and
    jargs the plant's arguments of its element's force and Jacobian functions
    (:func:`element_forces`, :func:`element_jacobian`). The field types follow the arrays given (numba
    compiles the constructor once per process, about 0.5 s)."""

    def __new__(cls, *fields):
        return structref.StructRefProxy.__new__(cls, *fields)

    @property
    def q0(self) -> np.ndarray:
        """The coordinates at the start of the next step (the state reached), the element's order."""
        return _get_q0(self)

    @property
    def v0(self) -> np.ndarray:
        """The velocities at the start of the next step."""
        return _get_v0(self)

    @property
    def cnt(self) -> np.ndarray:
        """The counters (C_STEPS ...)."""
        return _get_cnt(self)


@njit(cache=True)
def _get_q0(st):
    return st.q0


@njit(cache=True)
def _get_v0(st):
    return st.v0


@njit(cache=True)
def _get_cnt(st):
    return st.cnt


#: the fields of GAState, in the constructor's order
GA_FIELDS = ("q", "v", "a", "aalg", "q0", "v0", "a0", "aalg0", "dlt", "ref", "mass", "S", "Sinv", "r", "dx",
             "tang", "par", "cnt", "eargs", "jargs")
structref.define_proxy(GAState, GAStateType, list(GA_FIELDS))


# ---- the plants' rig elements -------------------------------------------------------------------------
def element_forces(st):
    """F(q, v), the generalized forces of the plant's rig element at (st.q, st.v) (the element's
    own array). Chosen at compile time by the plant's argument tuple: the 3D plant's
    (:func:`cdso_twin.rig3d.rig3d_forces`) or the reduced plant's
    (:func:`cdso_twin.rig_reduced.element_forces`)."""
    raise NotImplementedError("element_forces is compiled into the integrator's numba code")


def element_jacobian(st, gp):
    """-(dF/dDelta + gp dF/dv) of the plant's rig element at (st.q, st.v): the 3D plant's coloured
    differences along the rotation increments (:func:`cdso_twin.rig3d.rig3d_jacobian` with
    ``st.tang``) or the reduced plant's analytic Jacobian (its forces depend on v only)."""
    raise NotImplementedError("element_jacobian is compiled into the integrator's numba code")


def _is_reduced(st) -> bool:
    return len(st.field_dict["eargs"]) == REDUCED_ELEMENT_ARGS


@overload(element_forces)
def _element_forces(st):
    if _is_reduced(st):
        return lambda st: reduced_forces(st.q, st.v, *st.eargs)
    return lambda st: rig3d_forces(st.q, st.v, *st.eargs)


@overload(element_jacobian)
def _element_jacobian(st, gp):
    if _is_reduced(st):
        return lambda st, gp: reduced_jacobian(st.v, gp, *st.jargs)
    return lambda st, gp: rig3d_jacobian(st.q, st.v, 1.0, gp, st.tang, *st.jargs)


# ---- one step -----------------------------------------------------------------------------------------
@njit(cache=True)
def _positions(st):
    """The rotation coordinates of q from the start of the step and the increments dlt."""
    ref = st.ref
    nu0 = np.empty(3)
    nu = np.empty(3)
    for b in range(st.dlt.shape[0]):
        o = 6 * b + 3
        for i in range(3):
            nu0[i] = st.q0[o + i] + ref[o + i]
        compose_rotation_vectors(nu0, st.dlt[b], nu)
        for i in range(3):
            st.q[o + i] = nu[i] - ref[o + i]


@njit(cache=True)
def residual(st):
    """r = M a + w x (J w) - F(q, v); returns its L2 norm (Exudyn's Newton error, unscaled)."""
    F = element_forces(st)
    st.cnt[C_RESIDUALS] += 1
    m, a, v, r = st.mass, st.a, st.v, st.r
    for k in range(r.shape[0]):
        r[k] = m[k] * a[k] - F[k]
    for b in range(st.dlt.shape[0]):          # the gyroscopic term w x (J w), J = diag(m[o:o+3])
        o = 6 * b + 3
        wx, wy, wz = v[o], v[o + 1], v[o + 2]
        hx, hy, hz = m[o] * wx, m[o + 1] * wy, m[o + 2] * wz
        r[o] += wy * hz - wz * hy
        r[o + 1] += wz * hx - wx * hz
        r[o + 2] += wx * hy - wy * hx
    s = 0.0
    for k in range(r.shape[0]):
        s += r[k] * r[k]
    return math.sqrt(s)


@njit(cache=True)
def iteration_matrix(st):
    """The iteration matrix S (module docstring) at the current state and its inverse Sinv;
    returns False if S is not finite (np.linalg.inv raises LinAlgError if it is singular)."""
    h, beta, gamma = st.par[P_H], st.par[P_BETA], st.par[P_GAMMA]
    am, af = st.par[P_AM], st.par[P_AF]
    bp = (1.0 - am) / (h * h * beta * (1.0 - af))
    gp = gamma / (h * beta)
    ref = st.ref
    T = np.empty((3, 3))
    Td = np.empty((3, 3))
    nu = np.empty(3)
    nb, n = st.dlt.shape[0], st.q.shape[0]
    for k in range(n):
        if not (math.isfinite(st.q[k]) and math.isfinite(st.v[k])):
            return False
    for b in range(nb):                       # rotation columns along T(nu)^-1 T(Delta) e_j
        o = 6 * b + 3
        for i in range(3):
            nu[i] = st.q[o + i] + ref[o + i]
        tangent_operator(nu, T)
        tangent_operator(st.dlt[b], Td)
        B = np.linalg.solve(T, Td)
        for i in range(3):
            for j in range(3):
                st.tang[b, 3 * i + j] = B[i, j]
    J = element_jacobian(st, gp)
    st.cnt[C_JACOBIANS] += 1
    S, m, v = st.S, st.mass, st.v
    sc = beta * h * h
    for i in range(n):
        for j in range(n):
            S[i, j] = sc * J[i, j]
        S[i, i] += sc * bp * m[i]
    for b in range(nb):                 # gamma' d(w x J w)/dw = gamma' ([w] J - [J w])
        o = 6 * b + 3
        w = v[o:o + 3]
        Jd = m[o:o + 3]
        hx, hy, hz = Jd[0] * w[0], Jd[1] * w[1], Jd[2] * w[2]
        G = np.array([[0.0, -w[2] * Jd[1] + hz, w[1] * Jd[2] - hy],
                      [w[2] * Jd[0] - hz, 0.0, -w[0] * Jd[2] + hx],
                      [-w[1] * Jd[0] + hy, w[0] * Jd[1] - hx, 0.0]])
        for i in range(3):
            for j in range(3):
                S[o + i, o + j] += sc * gp * G[i, j]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(S[i, j]):
                return False
    st.Sinv[:, :] = np.linalg.inv(S)          # LAPACK; a solve is then one product (0.9 us)
    return True


@njit(cache=True)
def _is_rotation(k, nb):
    """Whether coordinate k is a rotation coordinate (the first 6 nb are the bodies')."""
    return k < 6 * nb and k % 6 >= 3


@njit(cache=True)
def _predict(st):
    """Exudyn's predictor (ComputeNewtonUpdate, initial): q, v from the start of the step with the
    new algorithmic acceleration a* = (alpha_f a_n - alpha_m a*_n) / (1 - alpha_m), a = 0."""
    h, beta, gamma = st.par[P_H], st.par[P_BETA], st.par[P_GAMMA]
    am, af = st.par[P_AM], st.par[P_AF]
    nb = st.dlt.shape[0]
    for k in range(st.q.shape[0]):
        st.aalg[k] = (af * st.a0[k] - am * st.aalg0[k]) / (1.0 - am)
        dq = h * st.v0[k] + h * h * (0.5 - beta) * st.aalg0[k] + h * h * beta * st.aalg[k]
        st.v[k] = st.v0[k] + h * (1.0 - gamma) * st.aalg0[k] + h * gamma * st.aalg[k]
        st.a[k] = 0.0
        if _is_rotation(k, nb):
            st.dlt[k // 6, k % 6 - 3] = dq
        else:
            st.q[k] = st.q0[k] + dq
    _positions(st)


@njit(cache=True)
def step(st):
    """One time step from (q0, v0, a0, aalg0); on convergence the end of the step becomes the new
    start. Returns the Newton iterations (> 0), or -1 if Newton did not converge."""
    h, beta, gamma = st.par[P_H], st.par[P_BETA], st.par[P_GAMMA]
    am, af = st.par[P_AM], st.par[P_AF]
    rel, absol, contr = st.par[P_REL], st.par[P_ABS], st.par[P_CONTR]
    bp = (1.0 - am) / (h * h * beta * (1.0 - af))
    gp = gamma / (h * beta)
    sc = beta * h * h
    cnt = st.cnt
    n, nb = st.q.shape[0], st.dlt.shape[0]
    # the project's rule: a fresh Jacobian once C_REFRESH steps have needed a second iteration
    if cnt[C_REFRESH] > 0 and cnt[C_LAST_ITS] > 1:
        cnt[C_SLOW] += 1
        if cnt[C_SLOW] >= cnt[C_REFRESH]:
            cnt[C_WANT_JAC] = 1
            cnt[C_SLOW] = 0
    _predict(st)
    res0 = residual(st)
    if res0 <= absol:
        res0 = 2.0 * absol
    res = last = res0
    full = st.par[P_FULL] != 0.0
    restarted = False
    its = 0
    converged = False
    while its < MAX_ITERATIONS:
        its += 1
        cnt[C_ITERATIONS] += 1
        if cnt[C_WANT_JAC] or full:
            if not iteration_matrix(st):
                cnt[C_LAST_ITS] = its
                cnt[C_FAIL] = FAIL_NOT_FINITE
                return -1
            cnt[C_WANT_JAC] = 0
        for k in range(n):
            st.r[k] *= sc
        st.dx[:] = st.Sinv @ st.r
        for k in range(n):
            d = st.dx[k]
            if _is_rotation(k, nb):
                st.dlt[k // 6, k % 6 - 3] -= d
            else:
                st.q[k] -= d
            st.v[k] -= gp * d
            st.a[k] -= bp * d
        _positions(st)
        res = residual(st)
        if its <= 1 and res > res0:          # Exudyn's adaptInitialResidual
            res0 = last = res
        if res / res0 <= rel or res <= absol:
            converged = True
            break
        if not math.isfinite(res):
            if full:
                cnt[C_LAST_ITS] = its
                cnt[C_FAIL] = FAIL_NOT_FINITE
                return -1
            diverged = True
        else:
            diverged = False
        if not full and its > MAX_MODIFIED_ITERATIONS:
            cnt[C_WANT_JAC] = 1
        switch = False
        if not full and its > MAX_MODIFIED_ITERATIONS + MAX_RESTART_ITERATIONS:
            full = True
            switch = True
        c = res / last
        last = res
        if not full and (diverged or switch or (c > contr and its > 2)):
            cnt[C_WANT_JAC] = 1
            if restarted:
                full = True
            if diverged or c > 2.0 or full:
                restarted = True
                cnt[C_WANT_JAC] = 1
                res = last = res0
                _predict(st)
                residual(st)
    cnt[C_LAST_ITS] = its
    if not converged:
        cnt[C_FAIL] = FAIL_NEWTON
        return -1
    for k in range(n):
        st.aalg[k] += (1.0 - af) / (1.0 - am) * st.a[k]
        st.q0[k] = st.q[k]
        st.v0[k] = st.v[k]
        st.a0[k] = st.a[k]
        st.aalg0[k] = st.aalg[k]
    cnt[C_STEPS] += 1
    return its


@njit(cache=True)
def steps(st, n):
    """n time steps (one HIL period); returns the number made before a failure (n if none)."""
    for i in range(n):
        if step(st) < 0:
            return i
    return n


@njit(cache=True)
def start(st):
    """Start a run from (q0, v0): the initial accelerations a0 = M^-1 (F - w x J w) (Exudyn's
    computeInitialAccelerations, here with a diagonal mass matrix) and a*_0 = a0; the first step
    computes a Jacobian. Returns False if the accelerations are not finite."""
    n = st.q.shape[0]
    for k in range(n):
        st.q[k] = st.q0[k]
        st.v[k] = st.v0[k]
        st.a[k] = 0.0
    residual(st)                             # r = -(F - w x J w) at a = 0
    ok = True
    for k in range(n):
        st.a0[k] = -st.r[k] / st.mass[k]
        st.aalg0[k] = st.a0[k]
        st.a[k] = st.a0[k]
        if not math.isfinite(st.a0[k]):
            ok = False
    st.cnt[C_WANT_JAC] = 1
    st.cnt[C_SLOW] = 0
    st.cnt[C_LAST_ITS] = 0
    st.cnt[C_FAIL] = 0
    return ok


def generalized_alpha_parameters(spectral_radius: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of the spectral radius at infinity, as Exudyn computes them
    (CSolverImplicitSecondOrder: alpha_m = (2 rho - 1) / (rho + 1), alpha_f = rho / (rho + 1),
    gamma = 1/2 + alpha_f - alpha_m, beta = (gamma + 1/2)^2 / 4)."""
    rho = spectral_radius
    am = (2.0 * rho - 1.0) / (rho + 1.0)
    af = rho / (rho + 1.0)
    gamma = 0.5 + af - am
    return am, af, 0.25 * (gamma + 0.5) ** 2, gamma


def plant_masses(mbs, idx: np.ndarray) -> np.ndarray:
    """The diagonal mass matrix (n,) in the rig element's coordinate order (``idx``: the
    element's coordinates' global ODE2 indices) from the Exudyn system's items: ObjectRigidBody
    (mass on the position coordinates, principal inertias on the rotation coordinates),
    ObjectMass1D, ObjectRotationalMass1D. Raises ValueError for an item this integrator does not
    model (a connector, a load, a body whose centre of mass is off its node or whose inertia tensor
    is not diagonal in the body frame): those need Exudyn's solver (``integrator = "exudyn"``)."""
    n = mbs.systemData.ODE2Size()
    if len(idx) != n:
        raise ValueError(f"the numba integrator needs every coordinate in the rig element: it has {len(idx)} "
                         f"of the model's {n}")
    if mbs.systemData.NumberOfLoads():
        raise ValueError("the numba integrator does not model Exudyn loads (gravity belongs in the rig element)")
    M = np.zeros(n)
    for i in range(mbs.systemData.NumberOfObjects()):
        ob = mbs.GetObject(i)
        kind = ob["objectType"]
        if kind in ("Ground", "GenericODE2"):
            if kind == "GenericODE2" and np.any(np.asarray(ob["massMatrix"].GetPythonObject()) != 0.0):
                raise ValueError(f"object {i}: the numba integrator needs a user-function element without mass")
            continue
        if kind not in ("RigidBody", "Mass1D", "RotationalMass1D"):
            raise ValueError(f"object {i} ({kind}): the numba integrator does not model it; "
                             f"use solver.integrator = \"exudyn\"")
        i0 = mbs.GetNodeODE2Index(ob["nodeNumber"])
        if kind == "RigidBody":
            J = np.asarray(ob["inertia"], dtype=float)
            if np.any(np.asarray(ob["centerOfMass"]) != 0.0) or np.any(J[3:] != 0.0):
                raise ValueError(f"object {i}: the numba integrator needs the centre of mass at the node and "
                                 f"principal axes along the body frame")
            M[i0:i0 + 3] += ob["mass"]
            M[i0 + 3:i0 + 6] += J[:3]
        elif kind == "Mass1D":
            M[i0] += ob["mass"]
        else:
            M[i0] += ob["inertia"]
    mass = M[idx]
    if np.any(mass <= 0.0):
        raise ValueError("the numba integrator needs a positive mass or inertia on every coordinate")
    return np.ascontiguousarray(mass)


def new_state(plant, n_bodies: int, ref: np.ndarray, eargs: tuple, jargs: tuple) -> GAState:
    """The integrator's state for ``plant`` (its ``mbs``, ``_idx``, ``solver``, ``dt`` and ``kind``):
    n_bodies rigid bodies first in the element's coordinates, their reference ``ref``, and the
    element's force and Jacobian arguments (:func:`element_forces`, :func:`element_jacobian`)."""
    s = plant.solver
    am, af, beta, gamma = generalized_alpha_parameters(s.spectral_radius)
    if s.solver == "TrapezoidalIndex2":          # Newmark's trapezoidal rule, as Exudyn's
        am, af, beta, gamma = 0.0, 0.0, 0.25, 0.5
    rel, ab, con = s.newton(plant.kind)
    par = np.zeros(N_PAR)
    par[[P_H, P_AM, P_AF, P_BETA, P_GAMMA, P_REL, P_ABS, P_CONTR]] = \
        (plant.dt / s.steps_per_tick, am, af, beta, gamma, rel, ab, con)
    par[P_FULL] = 0.0 if s.modified_newton else 1.0
    cnt = np.zeros(N_CNT, dtype=np.int64)
    cnt[C_REFRESH] = s.refresh_steps_of(plant.kind) if s.modified_newton else 0
    n = len(plant._idx)
    z = lambda: np.zeros(n)
    return GAState(z(), z(), z(), z(), z(), z(), z(), z(), np.zeros((n_bodies, 3)), np.ascontiguousarray(ref, float),
                   plant_masses(plant.mbs, plant._idx), np.zeros((n, n)), np.zeros((n, n)), z(), z(),
                   np.zeros((n_bodies, 9)), par, cnt, eargs, jargs)


def state_of(plant, n_bodies: int, ref: np.ndarray, eargs: tuple, jargs: tuple) -> tuple[GAState, object]:
    """The plant's integrator state and its compiled :func:`steps` (FastCall), built at the first
    run and again whenever the plant's solver settings or HIL period have changed since (they are
    read into the state: the step size, the method's parameters, the Newton rules)."""
    from .jit import FastCall
    key = (plant.solver, plant.dt)
    if plant._ga is None or plant._ga_for != key:
        plant._ga = new_state(plant, n_bodies, ref, eargs, jargs)
        plant._ga_steps = FastCall(steps)
        plant._ga_for = key
    return plant._ga, plant._ga_steps


def global_state(st: GAState, idx: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The integrator's coordinates and velocities in Exudyn's global ODE2 order (n of them)."""
    q = np.zeros(n)
    qt = np.zeros(n)
    q[idx], qt[idx] = st.q0, st.v0
    return q, qt


def run(plant, st: GAState, run_steps, tick, t_end: float) -> None:
    """Integrate ``plant`` to t_end (s) from Exudyn's initial configuration (as Exudyn's solver
    starts), calling ``tick(t)`` at every HIL sample (False stops) and then the solver steps of one
    HIL period in one call (``run_steps``: :func:`steps` through its compiled entry point), the
    sampling of :func:`cdso_twin.solver.run_sampled`. The plant's ``_ga_live`` is True meanwhile
    (its sampling reads the integrator's state) and its ``_n_calls[0]`` grows with each call (an
    evaluation of the element to sample from); the state reached is left in Exudyn's current
    configuration. A step whose Newton fails raises RuntimeError saying when."""
    sd = plant.mbs.systemData
    cfg = plant._exu.ConfigurationType
    idx = plant._idx
    st.q0[:] = np.asarray(sd.GetODE2Coordinates(cfg.Initial))[idx]
    st.v0[:] = np.asarray(sd.GetODE2Coordinates_t(cfg.Initial))[idx]
    n_tick = plant.solver.steps_per_tick
    h = plant.dt / n_tick
    n_steps = max(1, int(round(t_end / h)))
    if not start(st):
        raise RuntimeError("numba integrator: the initial accelerations are not finite at t = 0.0000 s")
    calls = plant._n_calls
    calls[0] += 1                            # start() evaluated the element at the initial state
    plant._ga_live = True
    k = 0
    try:
        while k < n_steps and tick(k * h):
            n = min(n_tick, n_steps - k)
            try:
                done = run_steps(st, n)
            except np.linalg.LinAlgError:
                raise RuntimeError(f"numba integrator failed between t = {k * h:.4f} and {(k + n) * h:.4f} s "
                                   f"(the Newton iteration matrix is singular)") from None
            calls[0] += 1
            if done < n:
                why = (f"Newton did not converge in {MAX_ITERATIONS} iterations" if st.cnt[C_FAIL] == FAIL_NEWTON
                       else "the state became NaN or infinite")
                raise RuntimeError(f"numba integrator failed at t = {(k + done) * h:.4f} s ({why})")
            k += n
    finally:
        plant._ga_live = False
        q, qt = global_state(st, idx, sd.ODE2Size())
        sd.SetODE2Coordinates(q.tolist(), cfg.Current)
        sd.SetODE2Coordinates_t(qt.tolist(), cfg.Current)
