"""Solver settings: the one place where ``exu.SimulationSettings`` is filled in."""

from __future__ import annotations

from dataclasses import dataclass

from .params import ParameterError, Validated, param
from .plant import PLANT_3D, PLANT_REDUCED, REGISTRY

#: default Newton settings per plant (relative tolerance, absolute tolerance, modified-Newton
#: contractivity): each plant's ``newton`` in the registry (cdso_twin.plant.REGISTRY, where their
#: reasons are given)
PLANT_NEWTON = {name: entry.newton for name, entry in REGISTRY.items()}
#: default rig-element Jacobian and refresh per plant (jacobian, jacobian_refresh_steps)
PLANT_JACOBIAN = {name: entry.jacobian for name, entry in REGISTRY.items()}
#: jacobian_refresh_steps under the numba integrator, per plant. 3D: a Jacobian (0.25 ms) costs as
#: much as 25 residuals, twice its share under Exudyn's solver, and refreshing after 8 instead of 4
#: slow steps makes the nominal test's steps 13-17 % cheaper (2.2 residuals a step either way;
#: bench/bench_3d.py, docs/benchmarks.md "The 3D plant"). Reduced: its analytic Jacobian and the
#: inverse cost about 5 residuals (2.7 against 0.5 us); 4 was faster than 1 or full Newton on the
#: nominal test (4.6 s against 5.1 and 5.0 s, bench/bench_nominal.py on a busy machine)
NUMBA_REFRESH_STEPS = {PLANT_3D: 8, PLANT_REDUCED: 4}


@dataclass(frozen=True)
class SolverSettings(Validated):
    """Time integration of the Exudyn plant.

    The defaults (implicit generalized-alpha, one step per HIL period, modified Newton) were
    chosen from the accuracy check against a run with a 10x smaller step (tests/test_rig_reduced.py
    and docs/validation.md, "Numerical methods").
    """

    solver: str = param("GeneralizedAlpha", choices=("GeneralizedAlpha", "TrapezoidalIndex2"),
                        doc="Exudyn implicit dynamic solver")
    steps_per_tick: int = param(1, ge=1, le=100, doc="solver steps per HIL period")
    spectral_radius: float = param(0.8, ge=0.0, le=1.0, doc="generalized-alpha spectral radius at infinity")
    newton_relative_tolerance: float | None = param(
        None, gt=0.0, doc="Newton relative tolerance (unset: the plant's default, PLANT_NEWTON)")
    newton_absolute_tolerance: float | None = param(
        None, gt=0.0, doc="Newton absolute tolerance (unset: the plant's default, PLANT_NEWTON)")
    modified_newton: bool = param(True, doc="modified Newton (Jacobian reused while it converges)")
    modified_newton_contractivity: float | None = param(
        None, gt=0.0, lt=1.0, doc="modified Newton: the Jacobian is refreshed when an iteration reduces "
                                  "the error by less than this factor (unset: the plant's default, PLANT_NEWTON)")

    suspension: str = param(
        "element", choices=("element", "connectors"), plants=("3d",),
        doc="3D plant: the suspension, the axial links and gravity computed inside the numba rig element "
            "(element: 1.4 us a residual) or as 26 Exudyn connectors and body loads (connectors: 16 us); "
            "the same forces")
    integrator: str | None = param(
        None, choices=("exudyn", "numba"),
        doc="who integrates the plant's Exudyn model: Exudyn's implicit solver (exudyn: it calls the rig element's "
            "user functions through Python at every Newton iteration and the HIL hook at every step) or the same "
            "generalized-alpha method and Newton rules in numba, one call per HIL period (numba: "
            "cdso_twin.integrator, with the element's Jacobian; on the 3D plant it needs suspension = \"element\"); "
            "unset: numba on the 3D plant where it can run, exudyn on the reduced plant (the reference of the "
            "paper's figures)")
    jacobian: str | None = param(
        None, choices=("element", "exudyn"),
        doc="the rig element's Jacobian: its own (element; 3D plant: coloured finite differences in numba, "
            "0.2 ms; reduced plant: analytic) or Exudyn's numerical differentiation (exudyn: 133 resp. 25 "
            "Python calls of the element); unset: the element's under integrator = \"numba\", else the "
            "plant's default (PLANT_JACOBIAN: 3D element, reduced exudyn)")
    jacobian_refresh_steps: int | None = param(
        None, ge=0, le=1000,
        doc="modified Newton: the Jacobian is refreshed once this many steps have needed a second Newton "
            "iteration since the last refresh (3D plant: most steps then converge in one, 2.2 residuals a "
            "step instead of 3.5, one Jacobian every ~25 steps); 0: only when an iteration reduces the error "
            "by less than modified_newton_contractivity (Exudyn's rule); unset: the plant's default (3D 4, "
            "reduced 0; under the numba integrator NUMBA_REFRESH_STEPS: 3D 8, reduced 4)")

    def _check(self, source: str, prefix: str) -> None:
        p = f"{prefix}." if prefix else ""
        if self.integrator == "numba":
            if self.suspension != "element":
                raise ParameterError(source, p + "integrator",
                                     "\"numba\" integrates the rig element's forces only: it needs "
                                     "suspension = \"element\", got \"connectors\"")
            if self.jacobian == "exudyn":
                raise ParameterError(source, p + "integrator",
                                     "\"numba\" uses the rig element's own Jacobian: it needs jacobian = \"element\" "
                                     "or unset, got \"exudyn\"")

    def integrator_of(self, plant: str) -> str:
        """Who integrates ``plant``: the integrator set, else numba on the 3D plant where it can run
        (the suspension in the element, the element's Jacobian), else Exudyn."""
        if self.integrator is not None:
            return self.integrator
        if plant == PLANT_3D and self.suspension == "element" and \
                (self.jacobian or PLANT_JACOBIAN[plant][0]) == "element":
            return "numba"
        return "exudyn"

    def jacobian_of(self, plant: str) -> str:
        """The rig element's Jacobian on ``plant``: the one set, else the element's under the numba
        integrator, else the plant's default."""
        if self.jacobian is not None:
            return self.jacobian
        return "element" if self.integrator == "numba" else PLANT_JACOBIAN[plant][0]

    def refresh_steps_of(self, plant: str) -> int:
        """jacobian_refresh_steps on ``plant``: the value set, else the plant's default
        (:data:`NUMBA_REFRESH_STEPS` under the numba integrator)."""
        n = self.jacobian_refresh_steps
        if n is not None:
            return n
        if self.integrator_of(plant) == "numba":
            return NUMBA_REFRESH_STEPS.get(plant, PLANT_JACOBIAN[plant][1])
        return PLANT_JACOBIAN[plant][1]

    def newton(self, plant: str) -> tuple[float, float, float]:
        """(relative tolerance, absolute tolerance, contractivity): those set, else the plant's."""
        rel, ab, con = PLANT_NEWTON[plant]
        pick = lambda v, d: d if v is None else v
        return (pick(self.newton_relative_tolerance, rel), pick(self.newton_absolute_tolerance, ab),
                pick(self.modified_newton_contractivity, con))

    def simulation_settings(self, dt_hil: float, t_end: float, plant: str = PLANT_REDUCED):
        """exu.SimulationSettings for a run to t_end with `steps_per_tick` steps per HIL period."""
        import exudyn as exu

        s = exu.SimulationSettings()
        ti = s.timeIntegration
        h = dt_hil / self.steps_per_tick
        ti.numberOfSteps = max(1, int(round(t_end / h)))
        ti.endTime = ti.numberOfSteps * h
        ti.adaptiveStep = False          # a fixed grid keeps the HIL hook on the sample instants
        ti.verboseMode = 0
        ti.stepInformation = 0
        (ti.newton.relativeTolerance, ti.newton.absoluteTolerance,
         ti.newton.modifiedNewtonContractivity) = self.newton(plant)
        ti.newton.useModifiedNewton = self.modified_newton
        ti.generalizedAlpha.spectralRadius = self.spectral_radius
        ti.generalizedAlpha.computeInitialAccelerations = True
        if self.solver == "TrapezoidalIndex2":          # what SolveDynamic sets for this solver type
            ti.generalizedAlpha.useNewmark = True
            ti.generalizedAlpha.useIndex2Constraints = True
        s.solution.file.write = False
        s.solution.sensors.writePeriod = 1e9
        s.show.statistics = False
        s.show.computationTime = False
        return s


def run_sampled(mbs, settings: SolverSettings, plant: str, dt: float, t_end: float, tick) -> None:
    """Integrate ``mbs`` to t_end (s) with one HIL sample every dt (s): ``tick(t)`` is called at
    t = 0, dt, 2 dt, ... (False stops the run); solver sub-steps between samples hold the inputs.

    The solver object is driven directly (not SolveDynamic) so that a stop requested by the tick
    is not reported as a solver failure; a failure the tick did not ask for is raised as
    RuntimeError with the time reached. With ``jacobian_refresh_steps = n > 0`` (modified Newton)
    the n-th step since the last refresh that needed more than one Newton iteration makes
    the next step start with a fresh Jacobian (``solver.conv.jacobianUpdateRequested``).
    """
    import exudyn as exu

    stopped = [False]
    t_last = [0.0]
    t_next = [0.0]
    h = dt / settings.steps_per_tick

    def pre_step(mbs_, t):
        if refresh and solver.it.newtonSteps > 1:         # the last step needed a second iteration
            slow[0] += 1
            if slow[0] >= refresh:
                solver.conv.jacobianUpdateRequested = True
                slow[0] = 0
        t0 = t - h                   # Exudyn passes the end of the step; a tick is at its start
        if t0 < t_next[0] - 0.25 * h:
            return True              # a solver sub-step between two HIL samples: inputs held
        t_last[0] = t_next[0]
        t_next[0] += dt
        go = tick(t_last[0])
        stopped[0] = not go
        return go

    slow = [0]                       # steps with a second Newton iteration since the last refresh
    refresh = settings.refresh_steps_of(plant) if settings.modified_newton else 0
    solver = exu.MainSolverImplicitSecondOrder()
    mbs.SetPreStepUserFunction(pre_step)
    # (exudyn 1.13's stubs declare these methods without 'self': mypy cannot check the calls)
    ok = solver.SolveSystem(mbs, settings.simulation_settings(dt, t_end, plant))  # type: ignore[call-arg]
    mbs.SetPreStepUserFunction(0)
    if not ok and not stopped[0]:
        raise RuntimeError(f"Exudyn solver failed at t = {t_last[0]:.4f} s "
                           f"(Newton did not converge; "
                           f"{solver.GetErrorString().strip() or 'no message'})")  # type: ignore[misc]
