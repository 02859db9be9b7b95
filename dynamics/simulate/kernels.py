"""The ``"compiled"`` backend's kernels: the simulator's RK4 steps as CasADi graphs compiled to C.

The right-hand sides of :func:`dynamics.simulate.simulate_space` (here) and
:func:`dynamics.simulate.simulate_ground` (:mod:`.ground_graph`) are rebuilt with CasADi
``SX`` from :class:`dynamics.symbolic.SymbolicModel`, the same formulas as
:mod:`dynamics.simulate.numeric`; the RK4 step
(:func:`dynamics.simulate.integrator.rk4_step`) is the very function the numeric
backend runs.  State layouts: :class:`dynamics.simulate.layout.StateLayout`.

Around the RHS, an MX graph takes one RK4 step (inputs held over the step: arm torque,
sampled suspension references ``r, ṙ, r̈``, tension set-points, the rig's values; the
step's time since the rig sample passed in), and ``mapaccum`` repeats it over
the steps of one chunk (:func:`rk4_chunk`); on the ground, rig samples of 10 ms with the
reference the rig takes at each are chained in blocks (:mod:`.rig_sample`).  Only forward
evaluation is generated, no derivatives (DESIGN.md §3): the C file holds the RHS once and
calls it four times a step.  A robot's kernels are one library, compiled once and kept in the
disk cache (:mod:`dynamics.codegen`); a *recipe* keyed by the models' fingerprint and the
source of the modules that build the graphs finds it again without building them.

Kernels are kept per process, keyed by a fingerprint of the Pinocchio models (joints,
placements, inertias, frames) and the rig's structure (gravity, suspension geometry,
ideal or prescribed mode), so a payload added to a model in code gets its own kernel,
while a rig with other friction, pulley inertia, bias, servo gains and limits, wire modes
or DD motor law reuses it (those are inputs, :class:`dynamics.simulate.rig_values.RigValues`,
which may change at a rig sample).  The kernels are
immutable; each simulation binds its own buffers (:class:`dynamics.simulate.compiled_loop.KernelCall`).
"""

from __future__ import annotations

import hashlib
import pathlib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.codegen import compiled_bundle, indexed_library, read_recipe, recipe_key, write_recipe
from dynamics.errors import CompileError, UnsupportedJointError
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate.ground_graph import full_torque, ground_functions
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.ops import CASADI
from dynamics.simulate.rig_sample import sample_block
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate

SPACE_CHUNK_STEPS = 10
"""RK4 steps per compiled call in space (one Python round trip per chunk)."""
BLOCK_SAMPLES = 20
"""Rig samples per compiled call on the ground (:mod:`.rig_sample`): the Python work of a call
(~0.1 ms: its inputs, the checks, the recorded rows) spread over 200 ms of rig time (free-floating
rig, measured side by side: 170x real time against 150x with 10 samples a call)."""

_OPT = "-O3"
"""gcc's optimisation for the kernels: the free-floating rig's RK4 chunk runs 10-25 % faster than
at -O1 (37 against 49 µs a 10 ms sample on a quiet machine, 63 against 69 under load, measured side
by side), its library compiling in 5 against 3 s (once); the states agree to 1e-15."""
_MODULES = ("dynamics.simulate", "dynamics.symbolic", "dynamics.suspension", "dynamics.wires", "dynamics.robot",
            "dynamics.params")
"""The modules whose source builds the kernels' graphs: part of their recipes' key."""


@dataclass(frozen=True)
class SpaceKernels:
    """``chunk``: (x0 (nx,), tau (n_arm, steps), dt) -> x (nx, steps), the states after each
    step; ``step``: the same for one step.  Compiled, loaded with ``casadi.external``."""

    chunk: ca.Function
    step: ca.Function
    steps: int


@dataclass(frozen=True)
class GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground`, ``steps`` RK4 steps a rig sample.

    - ``block``: ``samples`` rig samples a call (:func:`.rig_sample.sample_block`); ``sample``: the
      same for one sample.  ``tau``: arm torques N·m (arm accelerations rad/s² in the prescribed
      mode).  The ideal rig ignores references and values.
    - ``step``: one RK4 step: (x0, tau (n_arm, 1), dt, since (1, 1), r, r_dot, r_ddot (4·ns each),
      nominal (nw,), rig (:meth:`RigValues.vector`)) -> x; ``since``: the step's start time after
      the rig sample, s (the sampled reference ``r, r_dot, r_ddot`` advances within the sample).
    - ``observe``: (x, nominal, rig) -> (ik, ik_plus, ik_minus (4·ns each), gimbal (3, nw),
      suspension point (3, nw) in W, m; tension (nw,) N, length (nw,) m, inclination (nw,) rad,
      rig_force (n_arm,) N·m, momentum (6,) N·s | N·m·s, kinetic_energy J).  ``ik`` is the
      suspension IK of the gimbals, ``ik_plus``/``ik_minus`` of the gimbals moved by
      ±IK_DIFFERENCE_STEP_S times their velocity; the tension is the set-point less the sensor
      bias plus the servo state (the set-point on the ideal rig); ``rig_force`` the rig's
      disturbance on the arm joints; momentum (centroidal, in W) and energy of the robot in 0 g,
      as :meth:`dynamics.simulate.numeric.RobotDynamics.momentum_and_energy`.  The same for
      both modes.  ``observe_block``: the same for the ``steps·samples`` states (nx, steps·samples)
      of a ``block``; ``observe_sample``: for the ``steps`` states of a ``sample``.
    """

    block: ca.Function
    sample: ca.Function
    step: ca.Function
    observe: ca.Function
    observe_block: ca.Function
    observe_sample: ca.Function
    steps: int
    samples: int


Kernels = TypeVar("Kernels", SpaceKernels, GroundKernels)


def available(build: Callable[[], Kernels]) -> Kernels | None:
    """The kernels ``build`` returns, or None (with a RuntimeWarning) where they cannot be
    built: no gcc, a failed compile or load, a joint the CasADi twin cannot express."""
    try:
        return build()
    except (RuntimeError, UnsupportedJointError, OSError) as error:
        warnings.warn(f"compiled simulation backend unavailable, running backend='numeric': {error}",
                      RuntimeWarning, stacklevel=3)
        return None


def _library(tag: str, key: str, build: Callable[[], dict[str, ca.Function]],
             cache_dir: pathlib.Path | None) -> dict[str, ca.Function]:
    """The kernels ``build`` makes (role: function), compiled into one cached library and
    loaded, found by their recipe (the fingerprint ``key`` and the source of :data:`_MODULES`)
    without calling ``build`` where the library exists; their inputs must be dense (buffers)."""
    recipe = recipe_key([key], _MODULES, _OPT)
    found = read_recipe(tag, recipe, cache_dir)
    if found is not None and found["meta"].get("roles"):
        names: dict[str, str] = found["meta"]["roles"]
        path = found["libraries"][tag]
    else:
        functions = build()
        for fun in functions.values():
            if not all(fun.sparsity_in(i).is_dense() for i in range(fun.n_in())):
                raise ValueError(f"{fun.name()}: an input is not dense")
        members = list(functions.values())
        path = indexed_library(tag, members, _OPT, lambda: compiled_bundle(members, tag, cache_dir=cache_dir,
                                                                            opt=_OPT), cache_dir=cache_dir)
        names = {role: fun.name() for role, fun in functions.items()}
        write_recipe(tag, recipe, {tag: path}, {"roles": names}, cache_dir)
    try:
        return {role: ca.external(name, str(path)) for role, name in names.items()}
    except RuntimeError as error:
        raise CompileError(f"cannot load {', '.join(names.values())} from {path}: {error}") from error


def rk4_chunk(rate: ca.Function, floating: bool, steps: int, name: str) -> ca.Function:
    """MX function (x0, tau[n_tau, steps], dt, [since[1, steps]], held...) -> states after each
    step (nx, steps).  ``rate``: (x, tau, [since], held...) -> ẋ; where its third input is
    ``since`` (the time since the rig sample, s) each step takes its own start time and each
    RK4 stage its stage time; the other inputs are held over the chunk."""
    timed = rate.n_in() > 2 and rate.name_in(2) == "since"
    x = ca.MX.sym("x", rate.size1_in(0))
    tau = ca.MX.sym("tau", rate.size1_in(1))
    dt = ca.MX.sym("dt")
    since = [ca.MX.sym("since")] if timed else []
    held = [ca.MX.sym(rate.name_in(i), rate.size1_in(i)) for i in range(2 + len(since), rate.n_in())]
    x_next = rk4_step(lambda t, state: rate(state, tau, *([t] if timed else []), *held),
                      since[0] if timed else 0.0, x, dt, floating, CASADI)
    step = ca.Function(f"{name}_step", [x, tau, dt, *since, *held], [x_next])
    accumulated = step.mapaccum(f"{name}_acc", steps)
    x0 = ca.MX.sym("x0", rate.size1_in(0))
    taus = ca.MX.sym("taus", rate.size1_in(1), steps)
    dt0 = ca.MX.sym("dt")
    since0 = [ca.MX.sym("since", 1, steps)] if timed else []
    held0 = [ca.MX.sym(h.name(), h.size1()) for h in held]
    states = accumulated(x0, taus, ca.repmat(dt0, 1, steps), *since0, *[ca.repmat(h, 1, steps) for h in held0])
    return ca.Function(f"{name}_{steps}", [x0, taus, dt0, *since0, *held0], [states],
                       ["x0", "tau", "dt", *(["since"] if timed else []), *[h.name() for h in held0]], ["x"])


def _space_rate(robot: RobotModel) -> ca.Function:
    twin = SymbolicModel(robot.with_gravity(0.0))
    layout = StateLayout(robot.model.nq, robot.model.nv)
    x = ca.SX.sym("x", layout.size)
    tau = ca.SX.sym("tau", len(robot.arm_joint_names))
    q, v = x[layout.q], x[layout.v]
    acceleration = twin.aba()(q, v, full_torque(robot, tau))
    return ca.Function("space_rate", [x, tau], [ca.cse(ca.vertcat(configuration_rate(robot.floating, q, v),
                                                                    acceleration))])


_KERNELS: dict[str, SpaceKernels | GroundKernels] = {}


def space_kernels(robot: RobotModel, cache_dir: pathlib.Path | None = None) -> SpaceKernels:
    """Compiled RK4 kernels of :func:`dynamics.simulate.simulate_space` for ``robot``;
    raises :class:`dynamics.errors.CompileError` where gcc is missing or fails."""
    key = "space:" + _model_fingerprint(robot.model) + repr(tuple(robot.arm_v_indices)) + str(robot.floating)
    kernels = _KERNELS.get(key)
    if not isinstance(kernels, SpaceKernels):
        tag = f"space_{_short(key)}"

        def build() -> dict[str, ca.Function]:
            rate = _space_rate(robot)
            return {"chunk": rk4_chunk(rate, robot.floating, SPACE_CHUNK_STEPS, tag),
                    "step": rk4_chunk(rate, robot.floating, 1, tag)}
        found = _library(tag, key + repr(SPACE_CHUNK_STEPS), build, cache_dir)
        kernels = SpaceKernels(chunk=found["chunk"], step=found["step"], steps=SPACE_CHUNK_STEPS)
        _KERNELS[key] = kernels
    return kernels


def ground_kernels(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], ideal: bool, steps: int,
                   prescribed: bool = False, cache_dir: pathlib.Path | None = None) -> GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground` (``prescribed``: of
    :func:`dynamics.disturbance.predict_rig_disturbance`), ``steps`` RK4 steps a rig sample; raises
    :class:`dynamics.errors.CompileError` where gcc is missing or fails.  Of ``rig`` only the
    gravity and (ideal rig) the suspension height enter the graphs: its other values are inputs."""
    structure = ("ground:" + _model_fingerprint(robot.model)
                 + repr((robot.gimbal_frames, tuple(robot.arm_v_indices), robot.floating, rig.gravity_m_s2,
                         rig.suspension_height_m if ideal else None, ideal))
                 + "".join(_model_fingerprint(arm.model) + repr((arm.params.geometry_m, arm.mount, arm.name))
                           for arm in arms))
    key = structure + repr((prescribed, steps, BLOCK_SAMPLES))
    kernels = _KERNELS.get(key)
    if not isinstance(kernels, GroundKernels):
        tag = f"ground_{_short(key)}"

        def build() -> dict[str, ca.Function]:
            rate, observe = ground_functions(robot, rig.gravity_m_s2, rig.suspension_height_m, arms, ideal,
                                             prescribed, tag)
            chunk = rk4_chunk(rate, robot.floating, steps, tag)
            return {"block": sample_block(chunk, observe, steps, BLOCK_SAMPLES, tag),
                    "sample": sample_block(chunk, observe, steps, 1, tag),
                    "step": rk4_chunk(rate, robot.floating, 1, tag), "observe": observe,
                    "observe_block": _mapped(observe, steps * BLOCK_SAMPLES),
                    "observe_sample": _mapped(observe, steps)}
        found = _library(tag, key, build, cache_dir)
        kernels = GroundKernels(**found, steps=steps, samples=BLOCK_SAMPLES)
        _KERNELS[key] = kernels
    return kernels


def _mapped(observe: ca.Function, count: int) -> ca.Function:
    """``observe`` of ``count`` states (nx, count) at once, ``nominal`` and ``rig`` held."""
    x = ca.MX.sym("x", observe.size1_in(0), count)
    nominal, rig = ca.MX.sym("nominal", observe.size1_in(1)), ca.MX.sym("rig", observe.size1_in(2))
    out = observe.map(count)(x, ca.repmat(nominal, 1, count), ca.repmat(rig, 1, count))
    return ca.Function(f"{observe.name()}_{count}", [x, nominal, rig], list(out), ["x", "nominal", "rig"],
                       observe.name_out())


def _model_fingerprint(model: pin.Model) -> str:
    """Digest of what the dynamics depend on: joints, parents, placements, inertias, frames, gravity."""
    digest = hashlib.sha256()
    for i in range(model.njoints):
        digest.update(f"{model.joints[i].shortname()}|{model.parents[i]}|{model.joints[i].idx_q}|"
                      f"{model.joints[i].idx_v}|".encode())
        if i > 0:
            digest.update(np.asarray(model.jointPlacements[i].homogeneous, dtype=float).tobytes())
            inertia = model.inertias[i]
            digest.update(np.concatenate([[inertia.mass], np.asarray(inertia.lever),
                                          np.asarray(inertia.inertia).ravel()]).tobytes())
            joint = model.joints[i]
            if "Unaligned" in joint.shortname():
                digest.update(np.asarray(joint.extract().axis, dtype=float).tobytes())
    for frame in model.frames:
        digest.update(f"{frame.name}|{frame.parentJoint}|".encode())
        digest.update(np.asarray(frame.placement.homogeneous, dtype=float).tobytes())
    digest.update(np.asarray(model.gravity.vector, dtype=float).tobytes())
    return digest.hexdigest()


def _short(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()[:10]
