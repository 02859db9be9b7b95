"""Forward simulation of the robot in space (0 g) and on the ground rig (1 g + wires).

Shaped like ``scipy.integrate.solve_ivp``: a torque input (a callable
``tau(t, q, v)`` or a :class:`TorqueSeries`), a time span, an initial state, and a
result with ``status`` (:class:`dynamics.outcome.Status`), ``message`` and time series:
a :class:`SimulationResult` from :func:`simulate_space`, a :class:`GroundResult` (the
rig's series and events too) from :func:`simulate_ground`.

Integrator (:mod:`.integrator`): classical fixed-step Runge-Kutta 4 on the state
``x = (q, v, tension-servo states, suspension q, suspension v)`` (:mod:`.layout`).  A
free-flyer base is integrated as an ODE in its position and quaternion
(``ṗ = R v_lin``, ``q̇uat = ½ quat ⊗ ω``) and the quaternion renormalised after each
step, so the scheme keeps its fourth order.  The step ``dt`` (default 1 ms)
divides the rig's 10 ms sampling period: torque samples, suspension references
and the rig's digital controllers change only at step boundaries, where RK4 needs
no smoothness; inside its sample a suspension reference advances as a polynomial of
the time since the sample, which each RK4 stage evaluates at its own time.  Local
error is O(dt⁵); at 1 ms the momentum of a free-floating manoeuvre is conserved to
about 1e-12 relative (tests/test_simulate.py); the error of the momentum grows as dt⁴
(about 1e-10 at 5 ms).

Backends (argument ``backend``):

- ``"compiled"`` (default): the same RK4 scheme on the same right-hand side,
  rebuilt with the CasADi twin of the models (:mod:`.kernels`) and compiled to C
  with gcc (cached by hash; the first run of a new model compiles for a few
  seconds), called through CasADi's buffers (:mod:`.compiled_loop`).  With a
  :class:`TorqueSeries` one compiled call integrates a whole chunk of steps (on the
  ground a block of 10 ms rig samples, the reference the rig takes at each sample
  computed inside the kernel (:mod:`.rig_sample`); 10 steps in space); a torque callable
  ``tau(t, q, v)`` is still called at every step with the current state, one
  compiled step per call.  It equals the numeric backend to round-off (about
  1e-12; tests/test_simulate.py checks 1e-9).  Without gcc it warns and runs
  ``"numeric"``.
- ``"numeric"``: a Python RK4 loop over Pinocchio (:mod:`.numeric`), the reference
  implementation.

The rig's values per wire and per suspension joint (friction, pulley inertia, sensor
bias, tension-loop frequency and damping, suspension-servo gains and limits), the wires'
modes (:class:`WireModes`: attached, frozen, saturated) and the DD motors' law
(:class:`MotorLaw`: torque limits, a holding controller) are :class:`RigValues`, inputs of
both backends and of the compiled kernels, so another rig never recompiles; a
:class:`RigChange` changes them at a rig sample during a run (a fault, a safety stop:
:mod:`dynamics.faults`, :mod:`dynamics.safety`).  A ground run records the rig's disturbance on the arm
(:attr:`GroundResult.rig_force`); :func:`dynamics.disturbance.predict_rig_disturbance`
runs the rig along a prescribed arm motion on the same loop.

Modules: :mod:`.inputs` (torques, schedules, checks), :mod:`.results` (results,
events, recorder), :mod:`.space`, :mod:`.ground` (the simulators),
:mod:`.rig_values` (the rig's run-time values), :mod:`.rig_changes` (their changes
during a run), :mod:`.suspension_servo` (the suspension servo law), :mod:`.wire_modes`
(a wire's tension and tension servo), :mod:`.motor_law` (what the DD motors apply),
:mod:`.ops` (NumPy and CasADi operations of the shared formulas), :mod:`.ground_graph`
(the rig's CasADi graphs), :mod:`.rig_sample` (rig samples chained in one graph),
:mod:`.ground_compiled` (the rig's compiled loop).
"""

from dynamics.simulate.ground import simulate_ground
from dynamics.simulate.inputs import BACKENDS, SuspensionSchedule, TorqueSeries
from dynamics.simulate.kernels import ground_kernels, space_kernels
from dynamics.simulate.motor_law import MotorLaw
from dynamics.simulate.results import GroundResult, SimulationEvent, SimulationResult
from dynamics.simulate.rig_changes import RigChange
from dynamics.simulate.rig_values import RigValues, TensionLoops
from dynamics.simulate.space import simulate_space
from dynamics.simulate.suspension_servo import ServoLaw
from dynamics.simulate.wire_modes import WireModes

__all__ = [
    "BACKENDS",
    "GroundResult",
    "MotorLaw",
    "RigChange",
    "RigValues",
    "ServoLaw",
    "SimulationEvent",
    "SimulationResult",
    "SuspensionSchedule",
    "TensionLoops",
    "TorqueSeries",
    "WireModes",
    "ground_kernels",
    "simulate_ground",
    "simulate_space",
    "space_kernels",
]
