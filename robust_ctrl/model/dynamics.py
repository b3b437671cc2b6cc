"""Rigid-body dynamics of one model through Pinocchio (ABA, RNEA, CRBA)."""

from __future__ import annotations

import copy
import os
from typing import Any

import numpy as np
import pinocchio as pin

from robust_ctrl._validation import FloatArray
from robust_ctrl.model.robot_model import RobotModel
from robust_ctrl.native.extension import model_unsupported, native_body

#: Batch rows per thread of ``pin.abaInParallel`` (measured: below 16 rows a
#: second thread costs more than it saves on the SCARA).
BATCH_PER_THREAD = 16


class RigidBodyDynamics:
    """Frictionless dynamics ``M(q) ddq + C(q, dq) dq + G(q) = tau`` of a model.

    Owns one ``pin.Data``; not thread-safe. Inputs are not checked here (this
    sits in the simulation's inner loop): callers check them once.

    Args:
        robot: The robot whose dynamics to evaluate.
        parallel_batches: Evaluate batches with ``pin.abaInParallel``
            (see :meth:`acceleration_batch`).
    """

    def __init__(self, robot: RobotModel, parallel_batches: bool = False) -> None:
        self.robot = robot
        self.parallel_batches = parallel_batches
        self.model = robot.model
        self.data = robot.model.createData()
        self.nq = robot.nq
        self.nv = robot.nv
        self.dof_names = robot.dof_names
        # every joint one-dimensional and not a circle (continuous joints have
        # nq = 2): q + v is then exactly pin.integrate
        self.euclidean = all(
            self.model.joints[j].nq == self.model.joints[j].nv
            for j in range(1, self.model.njoints)
        ) and all(self.model.joints[j].nv <= 1 for j in range(1, self.model.njoints))
        self._pool: pin.ModelPool | None = None
        # the compiled rebuild for batched RNEA (False: none), made when needed
        self._body: Any = None

    def __getstate__(self) -> dict[str, Any]:
        """What a pickle carries: not the compiled rebuild nor the thread pool.

        Neither pickles; the receiving process makes them again when needed.
        """
        state = dict(self.__dict__)
        state["_body"], state["_pool"] = None, None
        return state

    def __deepcopy__(self, memo: dict[int, Any]) -> RigidBodyDynamics:
        """A copy of its own model and data that shares the compiled rebuild.

        The rebuild is never written once made, so a law copied for each run
        of a campaign does not rebuild it (about 0.1 ms on the UR5).
        """
        copied = object.__new__(type(self))
        memo[id(self)] = copied
        for name, value in self.__getstate__().items():
            copied.__dict__[name] = copy.deepcopy(value, memo)
        copied._body = self._body
        return copied

    def acceleration(self, q: FloatArray, dq: FloatArray, tau: FloatArray):
        """Forward dynamics by ABA, shape (nv,), in rad / s^2."""
        return pin.aba(self.model, self.data, q, dq, tau)

    def acceleration_batch(self, Q: FloatArray, V: FloatArray, tau: FloatArray):
        """ABA on a batch of states, each array (B, n), result (B, nv).

        Row by row through ``pin.aba`` unless ``parallel_batches``: then one
        ``pin.abaInParallel`` call, on as many threads as the batch fills
        (:data:`BATCH_PER_THREAD` rows each). Measured on the SCARA, 8 rows:
        the parallel call makes a whole batched run 7 % faster, but its
        results differ from ``pin.aba`` in the last bits (1e-13 relative),
        which sgn switching amplifies; row by row keeps a batched run
        bit-identical to the same run alone.
        """
        if not self.parallel_batches or Q.shape[0] == 1:
            out = np.empty((Q.shape[0], self.nv))
            for b in range(Q.shape[0]):
                out[b] = pin.aba(self.model, self.data, Q[b], V[b], tau[b])
            return out
        threads = min(os.cpu_count() or 1, max(1, Q.shape[0] // BATCH_PER_THREAD))
        if self._pool is None or self._pool.size() < threads:
            self._pool = pin.ModelPool(self.model, threads)
        out = np.empty((Q.shape[0], self.nv))
        pin.abaInParallel(threads, self._pool, Q.T, V.T, tau.T, out.T)
        return out

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray):
        """Inverse dynamics by RNEA, shape (nv,), in N m."""
        return pin.rnea(self.model, self.data, q, dq, ddq)

    def inverse_dynamics_batch(
        self, Q: FloatArray, V: FloatArray, A: FloatArray
    ) -> FloatArray:
        """RNEA on a batch of states, Q (B, nq), V and A (B, nv); (B, nv), N m.

        One call into the compiled engine where it can rebuild the model
        (the same values as ``pin.rnea`` row by row, to the last bit, as a
        test holds), else ``pin.rnea`` row by row.
        """
        body = self.native_body()
        if body is None:
            return np.array(
                [
                    pin.rnea(self.model, self.data, q, v, a)
                    for q, v, a in zip(Q, V, A, strict=True)
                ]
            ).reshape(Q.shape[0], self.nv)
        return body.rnea(Q, V, A)

    def native_body(self) -> Any:
        """This model rebuilt in the compiled engine, or None where it cannot be.

        Built once, on first use (see :func:`robust_ctrl.native.native_body`).
        """
        if self._body is None:
            native = model_unsupported(self.model) is None
            self._body = native_body(self.model) if native else False
        return self._body or None

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia M(q) by CRBA, symmetric, shape (nv, nv)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """``C(q, dq) dq + G(q)``, shape (nv,), in N m."""
        return pin.nonLinearEffects(self.model, self.data, q, dq)

    def coriolis_matrix(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Christoffel-consistent C(q, dq) (``dM - 2C`` skew), shape (nv, nv)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def gravity(self, q: FloatArray) -> FloatArray:
        """Generalized gravity G(q), shape (nv,), in N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def integrate(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Configuration reached from q along tangent v, shape (nq,)."""
        return pin.integrate(self.model, q, v)

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """Tangent vector from q0 to q1 (``q1 - q0`` on Euclidean joints)."""
        return pin.difference(self.model, q0, q1)
