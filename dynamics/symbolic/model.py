"""The CasADi twin of a ``pinocchio.Model``: the model walk behind RNEA, ABA, CRBA, frames, COM, momentum.

Every algorithm walks the joints in Pinocchio's order (parents before children)
with the joint models of :mod:`dynamics.symbolic.joints` and the spatial algebra of
:mod:`dynamics.symbolic.spatial`; quantities of joint ``i`` are expressed in its
LOCAL frame, as in Pinocchio, SI units.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.errors import FrameNotFoundError
from dynamics.symbolic.joints import joint_from_model
from dynamics.symbolic.spatial import (
    Placement,
    RigidInertia,
    ang,
    cross_force,
    cross_motion,
    lin,
    solve_symmetric,
    symmetric,
)

__all__ = ["SymbolicModel"]


def _valid_identifier(name: str) -> str:
    """``name`` with every non-word character replaced by ``_`` (a C identifier for CasADi)."""
    return re.sub(r"\W", "_", name)


class SymbolicModel:
    """CasADi SX twin of a ``pinocchio.Model`` with Pinocchio's q/v layout.

    Every method returns a cached ``casadi.Function`` built from SX.  Inputs:
    ``q`` [nq] (free-flyer quaternion x y z w, assumed normalised), ``v`` [nv]
    and ``a`` [nv] in Pinocchio's convention (free-flyer velocity in the LOCAL
    base frame, linear first), ``tau`` [nv] generalized forces (N, N m).
    """

    def __init__(self, model: pin.Model) -> None:
        self._model = pin.Model(model)
        self._joints = {i: joint_from_model(self._model, i) for i in range(1, self._model.njoints)}
        self._functions: dict[str, ca.Function] = {}

    @property
    def nq(self) -> int:
        """Configuration dimension."""
        return int(self._model.nq)

    @property
    def nv(self) -> int:
        """Tangent (velocity) dimension."""
        return int(self._model.nv)

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names of all frames of the model, in Pinocchio order."""
        return tuple(frame.name for frame in self._model.frames)

    # ----- public functions -------------------------------------------------

    def rnea(self) -> ca.Function:
        """(q, v, a) -> tau [nv]: inverse dynamics including ``model.gravity``."""
        return self._cached("rnea", lambda: self._build_inverse_dynamics("rnea", with_fext=False))

    def rnea_fext(self) -> ca.Function:
        """(q, v, a, fext[6, njoints-1]) -> tau; column j-1 is the force on joint j's body in its LOCAL frame."""
        return self._cached("rnea_fext", lambda: self._build_inverse_dynamics("rnea_fext", with_fext=True))

    def aba(self) -> ca.Function:
        """(q, v, tau) -> a [nv]: Featherstone articulated-body forward dynamics."""
        return self._cached("aba", lambda: self._build_forward_dynamics("aba", with_fext=False))

    def aba_fext(self) -> ca.Function:
        """(q, v, tau, fext[6, njoints-1]) -> a; fext as in :meth:`rnea_fext`."""
        return self._cached("aba_fext", lambda: self._build_forward_dynamics("aba_fext", with_fext=True))

    def crba(self) -> ca.Function:
        """(q) -> M [nv, nv]: full symmetric joint-space inertia matrix (composite rigid bodies)."""
        return self._cached("crba", self._build_crba)

    def gravity(self) -> ca.Function:
        """(q) -> g [nv]: generalized gravity, equal to rnea(q, 0, 0)."""
        return self._cached("gravity", self._build_gravity)

    def nonlinear_effects(self) -> ca.Function:
        """(q, v) -> rnea(q, v, 0) [nv]: Coriolis, centrifugal and gravity terms."""
        return self._cached("nonlinear_effects", self._build_nonlinear_effects)

    def frame_placement(self, frame: str) -> ca.Function:
        """(q) -> (R [3,3], p [3] in m): placement oMf of ``frame`` in the world frame."""
        frame_id = self._frame_id(frame)
        return self._cached(f"frame_placement:{frame}", lambda: self._build_frame_placement(frame, frame_id))

    def frame_position(self, frame: str) -> ca.Function:
        """(q) -> p [3]: position of ``frame`` in the world frame (m)."""
        frame_id = self._frame_id(frame)
        return self._cached(f"frame_position:{frame}", lambda: self._build_frame_position(frame, frame_id))

    def integrate(self) -> ca.Function:
        """(q, v_dt) -> q_next, as ``pinocchio.integrate`` (free-flyer step via SE3 exp in the LOCAL frame)."""
        return self._cached("integrate", self._build_integrate)

    def com(self) -> ca.Function:
        """(q) -> c [3]: centre of mass in the world frame (m)."""
        return self._cached("com", self._build_com)

    def centroidal_momentum(self) -> ca.Function:
        """(q, v) -> h [6]: momentum about the COM in world axes, as ``pinocchio.computeCentroidalMomentum``.

        Linear (kg m/s) first, then angular (kg m^2/s).
        """
        return self._cached("centroidal_momentum", self._build_centroidal_momentum)

    # ----- helpers ----------------------------------------------------------

    def _cached(self, key: str, build: Callable[[], ca.Function]) -> ca.Function:
        if key not in self._functions:
            self._functions[key] = build()
        return self._functions[key]

    def _frame_id(self, frame: str) -> int:
        if not self._model.existFrame(frame):
            raise FrameNotFoundError(frame, self.frame_names)
        return int(self._model.getFrameId(frame))

    def _symbols(self) -> dict[str, ca.SX]:
        njoints = self._model.njoints
        return {
            "q": ca.SX.sym("q", self.nq),
            "v": ca.SX.sym("v", self.nv),
            "a": ca.SX.sym("a", self.nv),
            "tau": ca.SX.sym("tau", self.nv),
            "fext": ca.SX.sym("fext", 6, njoints - 1),
        }

    def _joint_range(self) -> range:
        return range(1, self._model.njoints)

    def _q_slice(self, q: ca.SX, joint_id: int) -> ca.SX:
        start = self._model.joints[joint_id].idx_q
        return q[start : start + self._joints[joint_id].nq]

    def _v_slice(self, v: ca.SX, joint_id: int) -> ca.SX:
        start = self._model.joints[joint_id].idx_v
        return v[start : start + self._joints[joint_id].nv]

    def _parent(self, joint_id: int) -> int:
        return int(self._model.parents[joint_id])

    def _local_placements(self, q: ca.SX) -> list[Placement]:
        """liMi for every joint (index 0 is the universe identity)."""
        placements = [Placement.identity()]
        for i in self._joint_range():
            joint_placement = Placement.from_se3(self._model.jointPlacements[i])
            placements.append(joint_placement.compose(self._joints[i].transform(self._q_slice(q, i))))
        return placements

    def _world_placements(self, q: ca.SX) -> list[Placement]:
        """oMi for every joint."""
        local = self._local_placements(q)
        world = [local[0]]
        for i in self._joint_range():
            world.append(world[self._parent(i)].compose(local[i]))
        return world

    def _body_inertia(self, joint_id: int) -> RigidInertia:
        return RigidInertia.from_pinocchio(self._model.inertias[joint_id])

    def _gravity_bias(self) -> ca.SX:
        """Root acceleration -g, a spatial motion in the world frame."""
        gravity = self._model.gravity
        return ca.SX(ca.DM(-np.concatenate([gravity.linear, gravity.angular])))

    def _body_velocities(self, local: list[Placement], v: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:
        """Body spatial velocities and joint velocities S_i qd_i, in local frames."""
        velocities = [ca.SX.zeros(6)]
        joint_velocities = [ca.SX.zeros(6)]
        for i in self._joint_range():
            joint_velocity = ca.mtimes(self._joints[i].subspace, self._v_slice(v, i))
            parent_velocity = local[i].motion_to_child(velocities[self._parent(i)])
            velocities.append(parent_velocity + joint_velocity)
            joint_velocities.append(joint_velocity)
        return velocities, joint_velocities

    def _inverse_dynamics(self, q: ca.SX, v: ca.SX, a: ca.SX, fext: ca.SX | None) -> ca.SX:
        local = self._local_placements(q)
        velocities, joint_velocities = self._body_velocities(local, v)
        accelerations = [self._gravity_bias()]
        forces = [ca.SX.zeros(6)]
        for i in self._joint_range():
            joint = self._joints[i]
            acceleration = (
                local[i].motion_to_child(accelerations[self._parent(i)])
                + ca.mtimes(joint.subspace, self._v_slice(a, i))
                + cross_motion(velocities[i], joint_velocities[i])
            )
            accelerations.append(acceleration)
            inertia = self._body_inertia(i)
            force = inertia.apply(acceleration) + cross_force(velocities[i], inertia.apply(velocities[i]))
            if fext is not None:
                force = force - fext[:, i - 1]
            forces.append(force)
        torques: list[ca.SX] = [ca.SX()] * self._model.njoints
        for i in reversed(self._joint_range()):
            torques[i] = ca.mtimes(self._joints[i].subspace.T, forces[i])
            parent = self._parent(i)
            if parent > 0:
                forces[parent] = forces[parent] + local[i].force_to_parent(forces[i])
        return ca.vertcat(*[torques[i] for i in self._ordered_by_velocity_index()])

    def _ordered_by_velocity_index(self) -> list[int]:
        return sorted(self._joint_range(), key=lambda i: self._model.joints[i].idx_v)

    def _forward_dynamics(self, q: ca.SX, v: ca.SX, tau: ca.SX, fext: ca.SX | None) -> ca.SX:
        local = self._local_placements(q)
        velocities, joint_velocities = self._body_velocities(local, v)
        njoints = self._model.njoints
        bias_accelerations = [ca.SX.zeros(6)] * njoints
        articulated = [ca.SX.zeros(6, 6)] * njoints
        bias_forces = [ca.SX.zeros(6)] * njoints
        for i in self._joint_range():
            bias_accelerations[i] = cross_motion(velocities[i], joint_velocities[i])
            inertia = self._body_inertia(i)
            articulated[i] = inertia.matrix()
            bias_forces[i] = cross_force(velocities[i], inertia.apply(velocities[i]))
            if fext is not None:
                bias_forces[i] = bias_forces[i] - fext[:, i - 1]

        projected: list[ca.SX] = [ca.SX()] * njoints
        joint_bias: list[ca.SX] = [ca.SX()] * njoints
        for i in reversed(self._joint_range()):
            subspace = self._joints[i].subspace
            projected[i] = ca.mtimes(articulated[i], subspace)
            joint_bias[i] = self._v_slice(tau, i) - ca.mtimes(subspace.T, bias_forces[i])
            parent = self._parent(i)
            if parent == 0:
                continue
            gain = self._articulated_gain(projected[i], subspace)
            reduced = self._reduced_inertia(articulated[i], gain, projected[i], subspace)
            passed_force = bias_forces[i] + ca.mtimes(reduced, bias_accelerations[i]) + ca.mtimes(gain, joint_bias[i])
            articulated[parent] = articulated[parent] + local[i].articulated_to_parent(reduced)
            bias_forces[parent] = bias_forces[parent] + local[i].force_to_parent(passed_force)

        accelerations = [self._gravity_bias()] + [ca.SX()] * (njoints - 1)
        joint_accelerations: list[ca.SX] = [ca.SX()] * njoints
        for i in self._joint_range():
            subspace = self._joints[i].subspace
            acceleration = local[i].motion_to_child(accelerations[self._parent(i)]) + bias_accelerations[i]
            rhs = joint_bias[i] - ca.mtimes(projected[i].T, acceleration)
            joint_accelerations[i] = solve_symmetric(ca.mtimes(subspace.T, projected[i]), rhs)
            accelerations[i] = acceleration + ca.mtimes(subspace, joint_accelerations[i])
        return ca.vertcat(*[joint_accelerations[i] for i in self._ordered_by_velocity_index()])

    @staticmethod
    def _reduced_inertia(articulated: ca.SX, gain: ca.SX, projected: ca.SX, subspace: ca.DM) -> ca.SX:
        """I^A - U D^-1 U^T; rows and columns along coordinate-axis subspace directions are exactly zero."""
        full = articulated - ca.mtimes(gain, projected.T)
        annihilated = {k for k in range(6) if any(abs(float(subspace[k, c])) == 1.0 for c in range(subspace.size2()))}
        return symmetric(lambda r, c: ca.SX(0) if r in annihilated or c in annihilated else full[r, c], 6)

    @staticmethod
    def _articulated_gain(projected: ca.SX, subspace: ca.DM) -> ca.SX:
        """U D^-1 with U = I^A S and D = S^T U (symmetric)."""
        joint_inertia = ca.mtimes(subspace.T, projected)
        if joint_inertia.shape == (1, 1):
            return projected / joint_inertia
        rows = [solve_symmetric(joint_inertia, projected[r, :].T) for r in range(projected.size1())]
        return ca.horzcat(*rows).T

    def _mass_matrix(self, q: ca.SX) -> ca.SX:
        local = self._local_placements(q)
        composite = [RigidInertia(ca.SX(0), ca.SX.zeros(3), ca.SX.zeros(3, 3))] + [
            self._body_inertia(i) for i in self._joint_range()
        ]
        blocks: dict[tuple[int, int], ca.SX] = {}
        for i in reversed(self._joint_range()):
            subspace_i = self._joints[i].subspace
            forces = ca.horzcat(*[composite[i].apply(ca.SX(subspace_i[:, k])) for k in range(subspace_i.size2())])
            blocks[i, i] = self._joint_block(subspace_i, forces)
            ancestor = i
            while self._parent(ancestor) > 0:
                forces = local[ancestor].forces_to_parent(forces)
                ancestor = self._parent(ancestor)
                blocks[ancestor, i] = ca.mtimes(self._joints[ancestor].subspace.T, forces)
                blocks[i, ancestor] = blocks[ancestor, i].T
            parent = self._parent(i)
            if parent > 0:
                composite[parent] = composite[parent] + local[i].inertia_to_parent(composite[i])
        return self._assemble_blocks(blocks)

    @staticmethod
    def _joint_block(subspace: ca.DM, forces: ca.SX) -> ca.SX:
        """``S^T F`` (symmetric), computing the upper triangle only."""
        return symmetric(lambda r, c: ca.mtimes(subspace[:, r].T, forces[:, c]), subspace.size2())

    def _assemble_blocks(self, blocks: dict[tuple[int, int], ca.SX]) -> ca.SX:
        order = self._ordered_by_velocity_index()
        rows = []
        for i in order:
            nv_i = self._joints[i].nv
            row = [blocks.get((i, j), ca.SX.zeros(nv_i, self._joints[j].nv)) for j in order]
            rows.append(ca.horzcat(*row))
        return ca.vertcat(*rows)

    # ----- builders ---------------------------------------------------------

    def _build_inverse_dynamics(self, name: str, with_fext: bool) -> ca.Function:
        s = self._symbols()
        fext = s["fext"] if with_fext else None
        tau = self._inverse_dynamics(s["q"], s["v"], s["a"], fext)
        inputs = [s["q"], s["v"], s["a"]] + ([s["fext"]] if with_fext else [])
        names = ["q", "v", "a"] + (["fext"] if with_fext else [])
        return ca.Function(name, inputs, [tau], names, ["tau"])

    def _build_forward_dynamics(self, name: str, with_fext: bool) -> ca.Function:
        s = self._symbols()
        fext = s["fext"] if with_fext else None
        acceleration = self._forward_dynamics(s["q"], s["v"], s["tau"], fext)
        inputs = [s["q"], s["v"], s["tau"]] + ([s["fext"]] if with_fext else [])
        names = ["q", "v", "tau"] + (["fext"] if with_fext else [])
        return ca.Function(name, inputs, [acceleration], names, ["a"])

    def _build_crba(self) -> ca.Function:
        q = self._symbols()["q"]
        return ca.Function("crba", [q], [self._mass_matrix(q)], ["q"], ["M"])

    def _build_gravity(self) -> ca.Function:
        q = self._symbols()["q"]
        zero = ca.SX.zeros(self.nv)
        return ca.Function("gravity", [q], [self._inverse_dynamics(q, zero, zero, None)], ["q"], ["g"])

    def _build_nonlinear_effects(self) -> ca.Function:
        s = self._symbols()
        effects = self._inverse_dynamics(s["q"], s["v"], ca.SX.zeros(self.nv), None)
        return ca.Function("nonlinear_effects", [s["q"], s["v"]], [effects], ["q", "v"], ["nle"])

    def _frame_world_placement(self, q: ca.SX, frame_id: int) -> Placement:
        frame = self._model.frames[frame_id]
        world = self._world_placements(q)
        return world[frame.parentJoint].compose(Placement.from_se3(frame.placement))

    def _build_frame_placement(self, frame: str, frame_id: int) -> ca.Function:
        q = self._symbols()["q"]
        placement = self._frame_world_placement(q, frame_id)
        name = f"frame_placement_{_valid_identifier(frame)}"
        return ca.Function(name, [q], [placement.rotation, placement.translation], ["q"], ["R", "p"])

    def _build_frame_position(self, frame: str, frame_id: int) -> ca.Function:
        q = self._symbols()["q"]
        placement = self._frame_world_placement(q, frame_id)
        name = f"frame_position_{_valid_identifier(frame)}"
        return ca.Function(name, [q], [placement.translation], ["q"], ["p"])

    def _build_integrate(self) -> ca.Function:
        s = self._symbols()
        q, dv = s["q"], s["v"]
        pieces = sorted(
            (self._model.joints[i].idx_q, self._joints[i].integrate(self._q_slice(q, i), self._v_slice(dv, i)))
            for i in self._joint_range()
        )
        q_next = ca.vertcat(*[piece for _, piece in pieces])
        return ca.Function("integrate", [q, dv], [q_next], ["q", "v_dt"], ["q_next"])

    def _com_expression(self, world: list[Placement]) -> ca.SX:
        weighted = ca.SX.zeros(3)
        total_mass = 0.0
        for i in self._joint_range():
            inertia = self._model.inertias[i]
            weighted = weighted + float(inertia.mass) * world[i].apply_point(ca.SX(ca.DM(inertia.lever)))
            total_mass += float(inertia.mass)
        return weighted / total_mass

    def _build_com(self) -> ca.Function:
        q = self._symbols()["q"]
        return ca.Function("com", [q], [self._com_expression(self._world_placements(q))], ["q"], ["com"])

    def _build_centroidal_momentum(self) -> ca.Function:
        s = self._symbols()
        q, v = s["q"], s["v"]
        local = self._local_placements(q)
        world = self._world_placements(q)
        velocities, _ = self._body_velocities(local, v)
        momentum = ca.SX.zeros(6)
        for i in self._joint_range():
            momentum = momentum + world[i].force_to_parent(self._body_inertia(i).apply(velocities[i]))
        com = self._com_expression(world)
        about_com = ca.vertcat(lin(momentum), ang(momentum) - ca.cross(com, lin(momentum)))
        return ca.Function("centroidal_momentum", [q, v], [about_com], ["q", "v"], ["h"])
