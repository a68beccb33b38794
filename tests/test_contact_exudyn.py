"""The hot path inside Exudyn: a wheelset on two rollers (ObjectGenericODE2 per wheel)."""


import numpy as np
import pytest

exu = pytest.importorskip("exudyn")

from cdso_twin.contact.hertz import hertz_from_load
from cdso_twin.contact.wheel_roller import D, DIAG_SIZE, WheelRollerPair, make_force_user_function


def test_wheelset_on_rollers_settles_and_rolls():
    from exudyn.utilities import Node1D, ObjectGenericODE2, ObjectRotationalMass1D, RigidBodyInertia

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    m, J, g = 1300.0, 160.0, 9.81
    V, rw, rr = 20.0, 0.445, 0.725
    omega_w0 = V / rw * 0.99                      # wheel 1 % slower than the rollers
    body = mbs.CreateRigidBody(
        inertia=RigidBodyInertia(mass=m, inertiaTensor=np.diag([700.0, J, 700.0])),
        referencePosition=[0, 0, 0], initialAngularVelocity=[0, omega_w0, 0],
        nodeType=exu.NodeType.RotationRotationVector, gravity=[0, 0, -g])
    nws = mbs.GetObject(body)["nodeNumber"]
    ground = mbs.CreateGround(referencePosition=[0, 0, 0])
    for y in (-1.0, 1.0):       # axle boxes held in x and y, free vertically
        mbs.CreateCartesianSpringDamper(itemNumbers=[ground, body], localPosition0=[0, y, 0],
                                        localPosition1=[0, y, 0], stiffness=[1e7, 1e7, 0],
                                        damping=[1e5, 1e5, 0])
    diags, rollers, pairs = [], [], []
    for side in ("left", "right"):
        pair = WheelRollerPair(side=side, damping=4e5)
        nr = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                initialVelocities=[-V / rr]))
        mbs.AddObject(ObjectRotationalMass1D(inertia=905.0, nodeNumber=nr, referencePosition=[0, 0, 0]))
        dg = np.zeros(DIAG_SIZE)
        fuf = make_force_user_function(pair, reference=[0.0] * 7, diagnostics=dg)
        mbs.AddObject(ObjectGenericODE2(nodeNumbers=[nws, nr], massMatrix=np.zeros((7, 7)),
                                        stiffnessMatrix=np.zeros((7, 7)),
                                        dampingMatrix=np.zeros((7, 7)), forceUserFunction=fuf))
        diags.append(dg)
        rollers.append(nr)
        pairs.append(pair)
    mbs.Assemble()
    s = exu.SimulationSettings()
    s.timeIntegration.numberOfSteps = 3000
    s.timeIntegration.endTime = 0.3
    s.timeIntegration.verboseMode = 0
    s.solution.file.write = False
    mbs.SolveDynamic(s, solverType=exu.DynamicSolverType.RK44)

    pos = mbs.GetNodeOutput(nws, exu.OutputVariableType.Position)
    w = mbs.GetNodeOutput(nws, exu.OutputVariableType.AngularVelocityLocal)
    wr = [mbs.GetNodeOutput(n, exu.OutputVariableType.Coordinates_t) for n in rollers]
    # static equilibrium: each wheel carries half the weight at its Hertz approach
    for dg, pair in zip(diags, pairs):
        assert dg[D["N"]] * dg[D["nz"]] == pytest.approx(m * g / 2, rel=1e-3)
        h = hertz_from_load(dg[D["N"]], dg[D["A"]], dg[D["B"]], pair.params[13])
        assert dg[D["delta"]] == pytest.approx(h.delta, rel=1e-3)
    assert -pos[2] == pytest.approx(diags[0][D["delta"]] / diags[0][D["nz"]], rel=2e-2)
    # the rollers pulled the wheel up to rolling speed (creepage from 1 % to almost 0) ...
    r_c = diags[0][D["rolling_radius"]]
    assert w[1] > omega_w0
    assert abs(diags[0][D["xi"]]) < 1e-3
    assert w[1] * r_c == pytest.approx(-wr[0] * rr, rel=2e-3)
    # ... and lost the corresponding angular momentum (roller speed is negative: |omega| fell)
    assert abs(wr[0]) < V / rr
    # angular momentum: J_w d(omega_w) = r_c * sum(impulses) = (r_c / r_r) * J_r * sum(d(omega_r))
    dL_wheel = J * (w[1] - omega_w0)
    dL_rollers = sum(905.0 * (x - (-V / rr)) for x in wr)
    assert dL_wheel > 0
    assert dL_wheel == pytest.approx(r_c / rr * dL_rollers, rel=2e-2)
