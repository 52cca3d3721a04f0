"""The regressor of any serial (or tree) arm by recursive Newton–Euler, numeric, built in ms.

Y(q, q̇, q̇r, q̈r) Θ = M(q) q̈r + C(q, q̇) q̇r + G(q), with C the Christoffel-symbol matrix
(C(q, a)b symmetric in a, b; Ṁ − 2C skew), evaluated without any symbolic work:

* The inverse dynamics is linear in each moving body's ten inertial parameters
  π = [m, m c_x, m c_y, m c_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz] (c the centre of mass, I the
  rotational inertia about the body origin, both in the body frame): the body's spatial force
  f = I a + v ×* I v is A(v, a) π with A a 6×10 matrix of its spatial velocity v and
  acceleration a (Atkeson, An & Hollerbach 1986; Khalil & Dombre, "Modeling, Identification
  and Control of Robots", 2002, ch. 9 and 12). Joint i's torque is τ_i = S_iᵀ Σ_{j ⪰ i} ᵢX_jᵀ
  A_j π_j (the forward pass of Featherstone's RNEA for v and a, the backward pass on the 6×10N
  matrices instead of forces).
* The Slotine–Li form: the bias term c(q, v) = C(q, v) v is quadratic in v, and the Christoffel
  C(q, a) b = ¼[c(q, a + b) − c(q, a − b)] (the polarization PAPER.md 2 and robot.py use). So
  three forward passes run side by side: (q̇ = 0, q̈ = q̈r, with gravity), (q̇ + q̇r, 0) and
  (q̇ − q̇r, 0), combined per body as A(0, a₁) + ¼[A(v₊, a₊) − A(v₋, a₋)], then one backward
  pass. Bodies welded to a moving body are lumped into its ten parameters (the map from the
  URDF's inertials is linear, and exact); bodies welded to the world do not enter.
* The base (identifiable) parameters: the full n×10N regressor stacked over random states
  (Gautier, "Numerical calculation of the base inertial parameters of robots", J. Robotic
  Systems 8(4), 1991), and of its columns, in body order, each one that is independent of the
  columns kept before it (:func:`independent_columns`: its part orthogonal to them above
  RANK_TOL times the largest column's norm). Y is those r columns; the others are exact
  combinations of them, Y_d = Y_b K (K by least squares, checked exact), so Θ = π_b + K π_d at
  the URDF's values (``theta_true``). The choice is canonical, the first independent columns
  in a fixed order, so that a scenario's Θ̂(0) means the same parameters on every machine: a
  rank-revealing QR with column pivoting (Gautier's choice, used here before) breaks ties
  between columns of equal norm (a distal link's mass appears with the same coefficients in
  several columns) by rounding, and the BLAS kernels of two CPUs (AVX2 against AVX-512) chose
  different base sets from the same states.

Cost: build O(n²) work (the regressor at S = 20 n states, one Gram–Schmidt pass over the
(S n)×10N stack), 0.08 s at n = 7; evaluation O(n) small numpy operations per pass (the
rotations and body matrices batched over all joints), about 0.1 ms at n = 7 in CPython.

This form is numeric, the reference: Drake's expression trees share no subexpression and
the recursion written on them grows exponentially with n, so the C++ backends take the same
recursion staged per link (:mod:`satfault_drake.rnea_symbolic`), checked against this one.
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant

# Random states of the base-parameter selection: STATES_PER_JOINT · n states (fixed seed: the
# same states on every machine).
STATES_PER_JOINT = 20
RANK_SEED = 20240214
# Numerical rank: a column's part orthogonal to the kept ones above this fraction of the
# largest column's norm (the stacked columns are of order 1 to 1e2 at random unit states; the
# dependent ones fall to rounding, or to the 1e-10 a URDF's rounded rpy angles leave).
RANK_TOL = 1e-9
# An inertial entry counts as a structural zero below this fraction of the body's largest one.
ZERO_TOL = 1e-12

PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
# The power of metres in each parameter's unit.
PARAMETER_LENGTH_POWER = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2, 2])


class NewtonEulerError(ValueError):
    """A plant whose regressor this module cannot write; one-line message."""


# [w]× as a gather from [w, 0]: entry (i, j) is sign · w[index].
_SKEW_INDEX = np.array([3, 2, 1, 2, 3, 0, 1, 0, 3])
_SKEW_SIGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])
# L(w) with I w = L(w) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], the same way.
_L_INDEX = np.array([0, 3, 3, 1, 2, 3, 3, 1, 3, 0, 3, 2, 3, 3, 2, 3, 0, 1])
_L_MASK = (_L_INDEX != 3).astype(float)


_C1 = np.array([1, 2, 0])
_C2 = np.array([2, 0, 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along the last axis (numpy's np.cross is ten times slower on small arrays)."""
    return a[..., _C1] * b[..., _C2] - a[..., _C2] * b[..., _C1]


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]× for w of shape (..., 3): shape (..., 3, 3)."""
    padded = np.concatenate([w, np.zeros((*w.shape[:-1], 1))], axis=-1)
    return (padded[..., _SKEW_INDEX] * _SKEW_SIGN).reshape(*w.shape[:-1], 3, 3)


def _inertia_times(w: np.ndarray) -> np.ndarray:
    """L(w) with I w = L(w) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], for w of shape (..., 3)."""
    padded = np.concatenate([w, np.zeros((*w.shape[:-1], 1))], axis=-1)
    return (padded[..., _L_INDEX] * _L_MASK).reshape(*w.shape[:-1], 3, 6)


def body_regressor(
    omega: np.ndarray, vel: np.ndarray, alpha: np.ndarray, acc: np.ndarray
) -> np.ndarray:
    """A(v, a), (..., 6, 10): the spatial force I a + v ×* I v of a body as A π.

    v = [ω; v_O] and a = [α; a_O] (spatial, at the body origin O, in body coordinates), each
    argument of shape (..., 3). With h = m c: n = I α + h × a_O + ω × (I ω + h × v_O)
    + v_O × (ω × h), f = α × h + m a_O + ω × (ω × h + m v_O).
    """
    W, V, Al, Ac = _skew(omega), _skew(vel), _skew(alpha), _skew(acc)
    out = np.empty((*omega.shape[:-1], 6, 10))
    out[..., :3, 0] = 0.0
    out[..., 3:, 0] = acc + (W @ vel[..., None])[..., 0]
    out[..., :3, 1:4] = V @ W - W @ V - Ac
    out[..., 3:, 1:4] = Al + W @ W
    out[..., :3, 4:] = _inertia_times(alpha) + W @ _inertia_times(omega)
    out[..., 3:, 4:] = 0.0
    return out


@dc.dataclass
class _Joint:
    parent: int  # index of the parent moving joint, -1 for the world
    revolute: bool
    axis: np.ndarray  # in the joint's frames F and M
    R0: np.ndarray  # pose of F in the parent moving body's frame
    p0: np.ndarray
    R1: np.ndarray  # pose of the child body in M
    p1: np.ndarray


class NewtonEulerModel:
    """The chain of a finalized continuous plant: its moving joints and lumped body parameters.

    ``full(q, v, b, a)`` is the n×10N regressor of all moving bodies' parameters, ``pi`` their
    values from the plant's (URDF's) inertials, ``body_names`` the moving bodies.
    """

    def __init__(self, plant: MultibodyPlant) -> None:
        joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
        moving = sorted(
            (j for j in joints if j.num_velocities() > 0), key=lambda j: j.velocity_start()
        )
        n = plant.num_velocities()
        free = sorted(plant.get_body(b).name() for b in plant.GetFloatingBaseBodies())
        if free:
            raise NewtonEulerError(
                f"body {free[0]!r} is free (not welded or jointed to the world); weld the "
                "arm's root (robot.base_link)"
            )
        if [j.velocity_start() for j in moving] != list(range(n)):
            raise NewtonEulerError("every moving joint must have one velocity")
        world = plant.world_body().index()
        inbound = {j.child_body().index(): j for j in joints}
        moving_index = {j.child_body().index(): k for k, j in enumerate(moving)}

        context = plant.CreateDefaultContext()

        def anchor(body_index: object) -> tuple[int, RigidTransform]:
            """(moving joint whose child carries the body, or -1; the body's pose in it)."""
            start = body_index
            while body_index != world and body_index not in moving_index:
                j = inbound.get(body_index)
                if j is None:
                    raise NewtonEulerError(
                        f"body {plant.get_body(body_index).name()!r} is free (not welded or "
                        "jointed to the world); weld the arm's root (robot.base_link)"
                    )
                if j.type_name() != "weld":
                    raise NewtonEulerError(f"joint {j.name()!r} of type {j.type_name()}")
                body_index = j.parent_body().index()
            X = plant.CalcRelativeTransform(  # only welds in between: the same at every q
                context,
                plant.get_body(body_index).body_frame(),
                plant.get_body(start).body_frame(),
            )
            return (-1 if body_index == world else moving_index[body_index]), X

        self.joints: list[_Joint] = []
        for j in moving:
            kind = j.type_name()
            if kind == "revolute":
                axis = np.asarray(j.revolute_axis(), dtype=float)
            elif kind == "prismatic":
                axis = np.asarray(j.translation_axis(), dtype=float)
            else:
                raise NewtonEulerError(
                    f"joint {j.name()!r} is {kind}; only revolute and prismatic joints"
                )
            parent, X_AP = anchor(j.parent_body().index())
            X_AF = X_AP @ j.frame_on_parent().GetFixedPoseInBodyFrame()
            X_MC = j.frame_on_child().GetFixedPoseInBodyFrame().inverse()
            self.joints.append(
                _Joint(
                    parent,
                    kind == "revolute",
                    axis / np.linalg.norm(axis),
                    X_AF.rotation().matrix(),
                    X_AF.translation().copy(),
                    X_MC.rotation().matrix(),
                    X_MC.translation().copy(),
                )
            )
        self.n = n
        self.anchor = anchor
        self.body_names = [j.child_body().name() for j in moving]
        # The parameters of each moving body: the bodies it carries, shifted into its frame.
        pi = np.zeros((n, 10))
        for i in range(plant.num_bodies()):
            body = plant.get_body(type(world)(i))
            if body.index() == world:
                continue
            M = body.default_spatial_inertia()
            if M.get_mass() == 0.0:
                continue
            k, X_KB = anchor(body.index())
            if k < 0:
                continue  # welded to the world: it never moves
            # About K's origin, in K (Shift takes p_BoKo_K = −p_KoBo_K).
            M_K = M.ReExpress(RotationMatrix(X_KB.rotation())).Shift(-X_KB.translation())
            I_K = M_K.CalcRotationalInertia()
            m, com = M_K.get_mass(), np.asarray(M_K.get_com())
            moments, products = np.asarray(I_K.get_moments()), np.asarray(I_K.get_products())
            pi[k] += np.concatenate([[m], m * com, moments, products])
        self.pi = pi.ravel()
        self._setup_arrays()

    def kinematics_key(self) -> bytes:
        """The digest of the kinematics (each joint's parent, kind, axis and fixed poses): what
        the regressor's values depend on, the masses (``pi``) left out."""
        digest = hashlib.sha256(repr(self.n).encode())
        for j in self.joints:
            digest.update(repr((j.parent, bool(j.revolute))).encode())
            for array in (j.axis, j.R0, j.p0, j.R1, j.p1):
                digest.update(np.asarray(array, dtype=float).tobytes())
        return digest.digest()

    def _setup_arrays(self) -> None:
        J = self.joints
        self._parent = [j.parent for j in J]
        self._rev = np.array([j.revolute for j in J])
        self._axis = np.array([j.axis for j in J])
        self._R0 = np.array([j.R0 for j in J])
        self._p0 = np.array([j.p0 for j in J])
        self._R1 = np.array([j.R1 for j in J])
        self._p1 = np.array([j.p1 for j in J])
        # The joint's axis in child coordinates, u = R_CM â, through the point p_CM.
        self._u = np.einsum("kji,kj->ki", self._R1, self._axis)  # R1ᵀ â
        self._p_CM = -np.einsum("kji,kj->ki", self._R1, self._p1)
        self._Ax = _skew(self._axis)
        self._AxAx = self._Ax @ self._Ax
        self._eye = np.eye(3)
        self._has_prismatic = bool(np.any(~self._rev))
        # anc[k, j] = 1 when joint j is joint k or one of its ancestors (j ⪯ k); desc = ancᵀ.
        anc = np.zeros((self.n, self.n))
        for k in range(self.n):
            j = k
            while j >= 0:
                anc[k, j] = 1.0
                j = self._parent[j]
        self._anc = anc
        self._desc10 = np.repeat(anc.T, 10, axis=1)  # desc over each body's 10 columns
        self._pose_key: bytes | None = None
        self._pose: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, o): each moving body's rotation (n, 3, 3) and origin (n, 3) in the world.

        The one sequential part of an evaluation (a parent before its children); the result
        of the last q is kept, since the reference and the regressor blocks ask at the same q.
        """
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if key == self._pose_key:
            return self._pose
        c, s = np.cos(q)[:, None, None], np.sin(q)[:, None, None]
        R_FM = self._eye + s * self._Ax + (1.0 - c) * self._AxAx  # Rodrigues
        if self._has_prismatic:
            R_FM[~self._rev] = np.eye(3)
        R0R = self._R0 @ R_FM
        R_PC = R0R @ self._R1
        p_PC = self._p0 + (R0R @ self._p1[:, :, None])[:, :, 0]
        if self._has_prismatic:
            p_FM = self._axis * np.where(self._rev, 0.0, q)[:, None]
            p_PC = p_PC + (self._R0 @ p_FM[:, :, None])[:, :, 0]
        R = np.empty((self.n, 3, 3))
        o = np.empty((self.n, 3))
        for k, p in enumerate(self._parent):
            if p < 0:
                R[k], o[k] = R_PC[k], p_PC[k]
            else:
                R[k] = R[p] @ R_PC[k]
                o[k] = o[p] + R[p] @ p_PC[k]
        self._pose_key, self._pose = key, (R, o)
        return R, o

    def _axes(self, R: np.ndarray, o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's unit axis z (n, 3) and a point r on it (n, 3), in the world."""
        z = (R @ self._u[:, :, None])[:, :, 0]
        r = o + (R @ self._p_CM[:, :, None])[:, :, 0]
        return z, r

    def full(
        self,
        q: np.ndarray,
        v: np.ndarray,
        qr_dot: np.ndarray,
        qr_ddot: np.ndarray,
        gravity: np.ndarray,
    ) -> np.ndarray:
        """The n×10N regressor of every moving body's parameters (Slotine–Li, Christoffel C).

        Spatial vectors in world coordinates (at the world origin), where a joint's motion
        axis is S_j = [z_j; r_j × z_j] (revolute) or [0; z_j] (prismatic) and Ṡ_j = V_j ×m S_j:
        V_k = Σ_{j⪯k} S_j q̇_j and A_k = a_g + Σ_{j⪯k} (S_j q̈_j + V_j ×m S_j q̇_j), sums over the
        chain, so everything but the poses is computed for all bodies at once. The passes
        q̇ ± q̇r side by side; A combined as a₁ + ¼(a₊ − a₋), since A(v, a) is linear in a.
        Each body's A(v, a) is taken in its own coordinates and its force brought back,
        F_k = ᵏX_Wᵀ A_k; τ_i = S_iᵀ Σ_{k⪰i} F_k π_k.
        """
        n = self.n
        R, o = self.poses(q)
        z, r = self._axes(R, o)
        S = np.zeros((n, 6))
        S[:, :3] = z * self._rev[:, None]
        S[:, 3:] = np.where(self._rev[:, None], _cross(r, z), z)
        qd = np.stack([v + qr_dot, v - qr_dot])  # (2, n)
        Sq = S[None] * qd[:, :, None]  # (2, n, 6)
        V = self._anc @ Sq  # (2, n, 6): V_k = Σ_{j⪯k} S_j q̇_j
        # V_j ×m (S_j q̇_j) = [ω × s_ω; ω × s_v + v × s_ω]
        w_, v_ = V[..., :3], V[..., 3:]
        s_w, s_v = Sq[..., :3], Sq[..., 3:]
        bias = np.concatenate([_cross(w_, s_w), _cross(w_, s_v) + _cross(v_, s_w)], -1)
        a_terms = S * qr_ddot[:, None] + 0.25 * (bias[0] - bias[1])
        A = self._anc @ a_terms
        A[:, 3:] -= gravity
        # Into each body's coordinates: ᵏX_W = [[Rᵀ, 0], [−Rᵀ[o]×, Rᵀ]].
        Rt = np.swapaxes(R, 1, 2)
        Ob = _skew(o)

        def to_body(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ang = (Rt @ x[..., :3, None])[..., 0]
            lin = (Rt @ (x[..., 3:] - _cross(o, x[..., :3]))[..., None])[..., 0]
            return ang, lin

        Vw, Vv = to_body(V)  # (2, n, 3) each: the passes q̇ ± q̇r
        Aw, Av = to_body(A)  # (n, 3) each
        # The body regressors A(0, a) + ¼[A(v₊, 0) − A(v₋, 0)] (see body_regressor).
        Wx = _skew(Vw)  # (2, n, 3, 3)
        Vx = _skew(Vv)
        body = np.zeros((n, 6, 10))
        wv = _cross(Vw, Vv)
        body[:, 3:, 0] = Av + 0.25 * (wv[0] - wv[1])
        h_top = Vx @ Wx - Wx @ Vx
        body[:, :3, 1:4] = -_skew(Av) + 0.25 * (h_top[0] - h_top[1])
        WW = Wx @ Wx
        body[:, 3:, 1:4] = _skew(Aw) + 0.25 * (WW[0] - WW[1])
        WL = Wx @ _inertia_times(Vw)
        body[:, :3, 4:] = _inertia_times(Aw) + 0.25 * (WL[0] - WL[1])
        # F = ᵏX_Wᵀ A: [[R, [o]× R], [0, R]] A; Y[i, k] = S_iᵀ F_k for k ⪰ i.
        F = np.empty((n, 6, 10))
        F[:, 3:] = R @ body[:, 3:]
        F[:, :3] = R @ body[:, :3] + Ob @ F[:, 3:]
        Y = S @ F.transpose(1, 0, 2).reshape(6, 10 * n)
        return Y * self._desc10

    def point_on(self, frame: object) -> tuple[int, np.ndarray]:
        """(moving body, position in its frame) of a plant frame's origin, for kinematics()."""
        k, X_KB = self.anchor(frame.body().index())
        if k < 0:
            raise NewtonEulerError(f"frame {frame.name()!r} does not move with the arm")
        return k, (X_KB @ frame.GetFixedPoseInBodyFrame()).translation().copy()

    def kinematics(
        self, q: np.ndarray, v: np.ndarray, body: int, point: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, J, J̇) of a point fixed in moving body ``body`` (given in its frame), world frame.

        J_i = z_i × (x − r_i) (revolute) or z_i (prismatic) for the joints carrying the body;
        J̇_i = ż_i × (x − r_i) + z_i × (ẋ − ṙ_i), ż_i = ω_i × z_i, with ṙ_i the velocity of
        the point r_i of body i and ẋ = J q̇.
        """
        R, o = self.poses(q)
        z, r = self._axes(R, o)
        x = o[body] + R[body] @ point
        carries = self._anc[body] > 0  # joints j ⪯ body
        rev = self._rev[:, None]
        J = np.where(rev, _cross(z, x - r), z) * carries[:, None]  # (n, 3)
        # Angular velocity of each body, and the velocity of each joint's point r_i.
        wq = z * (v * self._rev)[:, None]  # (n, 3)
        omega = self._anc @ wq
        # ṙ_i = Σ_{j⪯i} J_j(r_i) q̇_j, J_j(r) = z_j × (r − r_j) or z_j.
        diff = r[:, None, :] - r[None, :, :]  # (i, j, 3): r_i − r_j
        Jr = np.where(rev[None], _cross(z[None], diff), z[None])  # (i, j, 3)
        r_dot = np.einsum("ijd,ij,j->id", Jr, self._anc, v)
        x_dot = J.T @ v
        z_dot = _cross(omega, z)
        Jd = (
            np.where(rev, _cross(z_dot, x - r) + _cross(z, x_dot - r_dot), _cross(omega, z))
            * carries[:, None]
        )
        return x, J.T, Jd.T


@dc.dataclass
class NewtonEulerData:
    """The base-parameter regressor: which columns of the full one, and Θ at the URDF's values."""

    n: int
    w: int
    columns: np.ndarray  # the base columns of the full regressor, (w,)
    theta_true: np.ndarray
    length_power: np.ndarray
    names: list[str]
    num_full: int  # 10 N, the full regressor's width
    build_s: float


def independent_columns(W: np.ndarray, tol: float) -> np.ndarray:
    """The columns of ``W``, in order, each independent of those kept before it: kept when its
    part orthogonal to them (Gram–Schmidt, applied twice) is above ``tol`` times the largest
    column's norm, the rank criterion of a pivoted QR. Deterministic where that QR is not: the
    order of the columns, not rounding, decides between equivalent choices."""
    scale = float(np.linalg.norm(W, axis=0).max(initial=0.0))
    basis = np.zeros((W.shape[0], 0))
    kept: list[int] = []
    for j in range(W.shape[1]):
        r = W[:, j].astype(float)
        for _ in range(2):
            r = r - basis @ (basis.T @ r)
        norm = float(np.linalg.norm(r))
        if norm > tol * scale:
            kept.append(j)
            basis = np.column_stack([basis, r / norm])
    return np.array(kept, dtype=np.int64)


# The base columns of the arms met in this process (_base_columns), by their kinematics, the
# gravity and the candidate columns: the points of a sweep over the masses (robot.mass_scale)
# and the controller's numbers share them. Oldest out past this many arms.
_BASE_COLUMNS: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
BASE_COLUMNS_MAX = 16


def _base_columns(
    model: NewtonEulerModel, gravity: np.ndarray, candidates: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The base columns among ``candidates`` (indices into them, in body order), the dependent
    ones, and K: each dependent column as a combination of the base ones. They are a function
    of the regressor, whose rows (random states) depend on the kinematics and the gravity
    alone, not on the masses: kept in memory by those, read-only."""
    key = hashlib.sha256(
        b"".join(
            [
                model.kinematics_key(),
                np.asarray(gravity, dtype=float).tobytes(),
                np.asarray(candidates, dtype=np.int64).tobytes(),
                repr((RANK_SEED, STATES_PER_JOINT, RANK_TOL)).encode(),
            ]
        )
    ).digest()
    found = _BASE_COLUMNS.get(key)
    if found is not None:
        return found
    n = model.n
    rng = np.random.default_rng(RANK_SEED)
    rows = []
    for _ in range(STATES_PER_JOINT * n):
        q = rng.uniform(-np.pi, np.pi, n)
        v, b, a = (rng.normal(size=n) for _ in range(3))
        rows.append(model.full(q, v, b, a, gravity)[:, candidates])
    W = np.vstack(rows)
    base = independent_columns(W, RANK_TOL)
    r = base.size
    dep = np.setdiff1d(np.arange(W.shape[1]), base)
    K = np.linalg.lstsq(W[:, base], W[:, dep], rcond=None)[0] if dep.size else np.zeros((r, 0))
    err = np.linalg.norm(W[:, base] @ K - W[:, dep], axis=0) if dep.size else np.zeros(0)
    col_norm = np.linalg.norm(W, axis=0)
    if np.any(err > 1e-8 * (col_norm[dep] + col_norm.max())):
        raise NewtonEulerError("a dependent regressor column is not an exact combination")
    K[np.abs(K) < 1e-12 * max(1.0, float(np.abs(K).max(initial=0.0)))] = 0.0
    order = np.argsort(candidates[base])  # keep the base columns in body order
    base, K = base[order], K[order]
    for array in (base, dep, K):
        array.setflags(write=False)
    while len(_BASE_COLUMNS) >= BASE_COLUMNS_MAX:
        del _BASE_COLUMNS[next(iter(_BASE_COLUMNS))]
    _BASE_COLUMNS[key] = (base, dep, K)
    return base, dep, K


def build(
    model: NewtonEulerModel, gravity: np.ndarray, structural_zeros: bool = True
) -> NewtonEulerData:
    """The base parameters of the model (see the module doc)."""
    start = time.perf_counter()
    n = model.n
    pi = model.pi
    candidates = np.arange(10 * n)
    if structural_zeros:
        per_body = np.abs(pi.reshape(n, 10)).max(axis=1, keepdims=True)
        scale = np.broadcast_to(np.maximum(per_body, 1e-300), (n, 10)).ravel()
        massless = np.repeat(pi.reshape(n, 10)[:, 0] == 0.0, 10)
        candidates = candidates[(np.abs(pi) > ZERO_TOL * scale) & ~massless]
    if candidates.size == 0:
        raise NewtonEulerError("the URDF has no moving body with mass")
    base, dep, K = _base_columns(model, gravity, candidates)
    r = base.size
    cols = candidates[base]
    theta = pi[cols] + (K @ pi[candidates[dep]] if dep.size else 0.0)

    def label(c: int) -> str:
        return f"{PARAMETER_NAMES[c % 10]}_{model.body_names[c // 10]}"

    names = []
    for i, c in enumerate(cols):
        text = label(int(c))
        for jj, d in enumerate(candidates[dep]):
            if K[i, jj] != 0.0:
                text += f" + {K[i, jj]:.12g}*{label(int(d))}"
        names.append(text)
    return NewtonEulerData(
        n=n,
        w=r,
        columns=cols,
        theta_true=np.asarray(theta, dtype=float),
        length_power=PARAMETER_LENGTH_POWER[cols % 10].astype(np.int64),
        names=names,
        num_full=10 * n,
        build_s=time.perf_counter() - start,
    )
