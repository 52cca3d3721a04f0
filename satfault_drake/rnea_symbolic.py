"""The Newton–Euler regressor, the end effector's kinematics and M(q) as staged expressions.

The same recursion as :meth:`satfault_drake.rnea_regressor.NewtonEulerModel.full` (numpy, the
reference) written on pydrake symbolic expressions for the C++ backends (``symbolic``,
``fused``, ``compiled``). Drake's expression trees share no subexpression at evaluation, and a
recursion written on them grows exponentially with the number of links (each rotation
R_k = R_{k-1} R_PC reads every entry of R_{k-1} three times). So each link's values are a
*stage*: the expressions of one link are written on variables standing for the values of the
links before it (``ops.share``, :class:`satfault_drake.ops.StagedOps`), and every expression
stays a few dozen nodes, whatever the number of links. The stages are grouped in waves: one
``share`` holds every value whose inputs are known by then (the pose of link k, the
velocities of link k − 1, the forces of link k − 2 …), so an arm of n links is about n + 3
stages, not 4n.

Per link k (world coordinates, at the world origin, as the numeric form):

* pose: R_k = R_parent R_PC(q_k), o_k = o_parent + R_parent p_PC(q_k), where
  R_PC = A₀ + sin q_k A₁ + cos q_k A₂ (Rodrigues' formula with the joint's fixed frames
  multiplied in: constant matrices, their structural zeros dropped);
* axis: S_k = [z_k; r_k × z_k] (revolute) or [0; z_k] (prismatic), z_k = R_k u_k;
* motion: V±_k = V±_parent + S_k (q̇ ± q̇r)_k, A_k = A_parent + S_k q̈r_k
  + ¼ (V+_k ×m S_k q̇+_k − V−_k ×m S_k q̇−_k), A_root = [0; −g];
* forces: the body regressor's base columns (see ``rnea_regressor.body_regressor``) in body
  coordinates, brought back to the world, F_k = ᵏX_Wᵀ A_k;
* Y[i, c] = S_iᵀ F_k[:, c] for the columns c of body k ⪰ i.

The kinematics of a point fixed in a body: x, J_i = z_i × (x − r_i), J̇_i = ż_i × (x − r_i)
+ z_i × (ẋ − ṙ_i) from the same poses and the spatial velocities at q̇; M(q) by the
composite-rigid-body algorithm, M_ij = S_iᵀ Iᶜ_j S_j for i ⪯ j (Iᶜ_j the spatial inertia of
body j and all it carries, in the world). Where a backend asks for the regressor's and the
reference's values in one set of expressions (``fused``), the poses are staged once.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable

import numpy as np
import pydrake.symbolic as sym

from satfault_drake.rnea_regressor import NewtonEulerModel

# A constant of a joint's fixed transforms counts as zero below this (rpy angles of ±π/2 give
# 6e-17 where the rotation has an exact zero).
CONSTANT_ZERO = 1e-15
# The values a set of staged operations has made, by the model and the q variables: the
# regressor's and the reference's (and the monitor's M) share the poses in one fused
# controller.
_STORES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _clean(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=float)
    x[np.abs(x) < CONSTANT_ZERO] = 0.0
    return x


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
        dtype=object,
    )


def _matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x with A numeric or symbolic (zeros written as nothing)."""
    return np.array([_dot(row, x) for row in A], dtype=object)


def _dot(a: np.ndarray, b: np.ndarray) -> object:
    total: object = 0.0
    for ai, bi in zip(a, b, strict=True):
        if _is_zero(ai) or _is_zero(bi):
            continue
        total = total + ai * bi
    return total


def _is_zero(x: object) -> bool:
    if isinstance(x, sym.Expression):
        return x.get_kind() == sym.ExpressionKind.Constant and x.Evaluate() == 0.0
    return isinstance(x, (int, float, np.floating)) and x == 0.0


def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    out = np.empty((A.shape[0], B.shape[1]), dtype=object)
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            out[i, j] = _dot(A[i], B[:, j])
    return out


def _expr(x: object) -> sym.Expression:
    if isinstance(x, sym.Expression):
        return x
    if isinstance(x, sym.Variable):
        return sym.Expression(x)
    return sym.Expression(float(x))


class _Store:
    """Staged values by item ((kind, link) or (kind,)), computed in waves: every item whose
    inputs are known is made, and each wave is one ``ops.share`` of the items made in it
    (their entries that are one variable or a constant need none)."""

    def __init__(self, ops: object) -> None:
        self.ops = ops
        self.values: dict[tuple, np.ndarray] = {}

    def __getitem__(self, item: tuple) -> np.ndarray:
        return self.values[item]

    def __contains__(self, item: tuple) -> bool:
        return item in self.values

    def make(self, items: dict[tuple, tuple[list[tuple], Callable[[], np.ndarray]]]) -> None:
        """Makes ``items`` (item -> (the items it reads, how to make it)), in waves."""
        with np.errstate(all="ignore"):  # Drake's arithmetic raises numpy's "invalid" flag
            self._make({k: v for k, v in items.items() if k not in self.values})

    def _make(self, todo: dict[tuple, tuple[list[tuple], Callable[[], np.ndarray]]]) -> None:
        while todo:
            ready = [k for k, (deps, _) in todo.items() if all(d in self.values for d in deps)]
            if not ready:
                raise ValueError(f"staged values with unmet inputs: {sorted(todo)[:3]}")
            made = [(k, np.asarray(todo.pop(k)[1](), dtype=object)) for k in ready]
            flat = [_expr(e) for _, value in made for e in value.ravel()]
            compound = [i for i, e in enumerate(flat) if e.get_kind() not in _SIMPLE]
            if compound:
                shared = self.ops.share(np.array([flat[i] for i in compound]))
                for i, e in zip(compound, shared, strict=True):
                    flat[i] = e
            k = 0
            for item, value in made:
                self.values[item] = np.array(flat[k : k + value.size], dtype=object).reshape(
                    value.shape
                )
                k += value.size


_SIMPLE = (sym.ExpressionKind.Var, sym.ExpressionKind.Constant)


def _quiet(method: Callable) -> Callable:
    """The method with numpy's floating-point flags ignored (Drake's symbolic arithmetic
    raises "invalid")."""

    def quiet(*args: object, **kwargs: object) -> object:
        with np.errstate(all="ignore"):
            return method(*args, **kwargs)

    quiet.__doc__ = method.__doc__
    return quiet


class StagedNewtonEuler:
    """The staged symbolic forms of a :class:`NewtonEulerModel` (see the module docstring).

    ``columns`` are the base columns of the full regressor (``NewtonEulerData.columns``),
    ``gravity`` the world's gravity vector.
    """

    def __init__(self, model: NewtonEulerModel, gravity: np.ndarray, columns: np.ndarray) -> None:
        self.model = model
        self.n = model.n
        self.gravity = np.asarray(gravity, dtype=float)
        self.columns = np.asarray(columns, dtype=np.int64)
        self.parent = list(model._parent)
        self.revolute = [bool(r) for r in model._rev]
        # R_PC = A0 + s A1 + c A2, p_PC = b0 + s b1 + c b2 (+ R0 â q, prismatic)
        self.rotation: list[tuple[np.ndarray, ...]] = []
        self.offset: list[tuple[np.ndarray, ...]] = []
        for k, joint in enumerate(model.joints):
            Ax = model._Ax[k]
            AxAx = Ax @ Ax
            R0, R1, p0, p1 = joint.R0, joint.R1, joint.p0, joint.p1
            if self.revolute[k]:
                A0, A1, A2 = R0 @ (np.eye(3) + AxAx) @ R1, R0 @ Ax @ R1, -(R0 @ AxAx @ R1)
                b0, b1, b2 = p0 + R0 @ (np.eye(3) + AxAx) @ p1, R0 @ Ax @ p1, -(R0 @ AxAx @ p1)
            else:
                A0, A1, A2 = R0 @ R1, np.zeros((3, 3)), np.zeros((3, 3))
                b0, b1, b2 = p0 + R0 @ p1, np.zeros(3), np.zeros(3)
            self.rotation.append(tuple(_clean(A) for A in (A0, A1, A2)))
            self.offset.append((*(_clean(b) for b in (b0, b1, b2)), _clean(R0 @ joint.axis)))
        self.u = [_clean(x) for x in model._u]
        self.p_CM = [_clean(x) for x in model._p_CM]
        # The base columns of each body: (body, [(column in Y, parameter 0..9)]).
        self.body_columns: dict[int, list[tuple[int, int]]] = {}
        for c, col in enumerate(self.columns):
            self.body_columns.setdefault(int(col) // 10, []).append((c, int(col) % 10))
        self.pi = model.pi.reshape(self.n, 10)
        self.children: list[list[int]] = [[] for _ in range(self.n)]
        for k, p in enumerate(self.parent):
            if p >= 0:
                self.children[p].append(k)

    def ancestors(self, k: int) -> list[int]:
        """Joint k and the joints before it on its chain (j ⪯ k)."""
        out = []
        while k >= 0:
            out.append(k)
            k = self.parent[k]
        return out

    def _store(self, ops: object, q: np.ndarray) -> _Store:
        """The staged values of ``ops`` at these q (one store per set of operations and q:
        the blocks of one fused controller share the poses)."""
        key = (id(self), tuple(str(e) for e in q))
        if not _weakrefable(ops):
            return _Store(ops)
        stores = _STORES.setdefault(ops, {})
        return stores.setdefault(key, _Store(ops))

    # ---- poses ---------------------------------------------------------------------------

    def _pose_items(self, q: np.ndarray, store: _Store) -> dict:
        """sin, cos of q; each link's pose [R_k, o_k] and axis S_k (item ("S", k))."""
        n = self.n
        items: dict = {("sc",): ([], lambda: np.concatenate([_sin_cos(e) for e in q]))}
        for k in range(n):
            p = self.parent[k]
            deps = [("sc",)] + ([("pose", p)] if p >= 0 else [])
            items["pose", k] = (deps, lambda k=k: self._pose(q, k, store))
            items["S", k] = ([("pose", k)], lambda k=k: self._axis(k, store))
        return items

    def _R(self, store: _Store, k: int) -> np.ndarray:
        return store["pose", k][:9].reshape(3, 3)

    def _o(self, store: _Store, k: int) -> np.ndarray:
        return store["pose", k][9:]

    def _pose(self, q: np.ndarray, k: int, store: _Store) -> np.ndarray:
        A0, A1, A2 = self.rotation[k]
        b0, b1, b2, slide = self.offset[k]
        if self.revolute[k]:
            s, c = store["sc",][2 * k], store["sc",][2 * k + 1]
            R_PC = np.array(
                [[_lin(A0[i, j], A1[i, j], A2[i, j], s, c) for j in range(3)] for i in range(3)],
                dtype=object,
            )
            p_PC = np.array([_lin(b0[i], b1[i], b2[i], s, c) for i in range(3)], dtype=object)
        else:
            R_PC = A0.astype(object)
            p_PC = np.array(
                [b0[i] + slide[i] * q[k] if slide[i] else b0[i] for i in range(3)], dtype=object
            )
        p = self.parent[k]
        if p < 0:
            return np.concatenate([R_PC.ravel(), p_PC])
        Rp = self._R(store, p)
        return np.concatenate([_matmul(Rp, R_PC).ravel(), self._o(store, p) + _matvec(Rp, p_PC)])

    def _axis(self, k: int, store: _Store) -> np.ndarray:
        Rk, ok = self._R(store, k), self._o(store, k)
        z = _matvec(Rk, self.u[k])
        if not self.revolute[k]:
            return np.concatenate([np.zeros(3, dtype=object), z])
        r = ok + _matvec(Rk, self.p_CM[k])
        return np.concatenate([z, _cross(r, z)])

    # ---- the regressor -------------------------------------------------------------------

    @_quiet
    def regressor(
        self, ops: object, q: np.ndarray, v: np.ndarray, b: np.ndarray, a: np.ndarray
    ) -> np.ndarray:
        """Y(q, q̇, q̇r, q̈r), n×w, as expressions of the inputs and the staged values."""
        n = self.n
        store = self._store(ops, q)
        items = self._pose_items(q, store)
        plus, minus = v + b, v - b
        for k in range(n):
            p = self.parent[k]
            deps = [("S", k)] + ([("motion", p)] if p >= 0 else [])
            items["motion", k] = (
                deps,
                lambda k=k: self._motion(k, store, plus[k], minus[k], a[k]),
            )
            if k in self.body_columns:
                items["local", k] = (
                    [("motion", k), ("pose", k)],
                    lambda k=k: self._local(k, store),
                )
                items["F", k] = ([("local", k)], lambda k=k: self._forces(k, store))
        store.make(items)
        Y = np.empty((n, self.columns.size), dtype=object)
        Y[:] = sym.Expression(0.0)
        for k, cols in self.body_columns.items():
            F = store["F", k]
            for i in self.ancestors(k):
                S = store["S", i]
                for j, (c, _) in enumerate(cols):
                    Y[i, c] = _expr(_dot(S, F[:, j]))
        return Y

    def _motion(self, k: int, store: _Store, qp: object, qm: object, qa: object) -> np.ndarray:
        """[V+_k, V−_k, A_k] (18)."""
        p = self.parent[k]
        Sk = store["S", k]
        sp, sm = Sk * qp, Sk * qm
        if p < 0:
            vp, vm = sp, sm
            base = np.concatenate([np.zeros(3), -self.gravity]).astype(object)
        else:
            parent = store["motion", p]
            vp, vm, base = parent[:6] + sp, parent[6:12] + sm, parent[12:]
        bias = _bias(vp, sp) - _bias(vm, sm)
        return np.concatenate([vp, vm, base + Sk * qa + 0.25 * bias])

    def _local(self, k: int, store: _Store) -> np.ndarray:
        """Body k's velocities and acceleration in its own coordinates: [ω+, v+, ω−, v−, α,
        a] (18)."""
        Rt, ok = self._R(store, k).T, self._o(store, k)
        m = store["motion", k]

        def to_body(x: np.ndarray) -> list[np.ndarray]:
            return [_matvec(Rt, x[:3]), _matvec(Rt, x[3:] - _cross(ok, x[:3]))]

        wp, lp = to_body(m[:6])
        wm, lm = to_body(m[6:12])
        aw, al = to_body(m[12:])
        return np.concatenate([wp, lp, wm, lm, aw, al])

    def _forces(self, k: int, store: _Store) -> np.ndarray:
        """F_k's base columns, 6 × (its columns): ᵏX_Wᵀ A(v, a) for body k."""
        Rk, ok = self._R(store, k), self._o(store, k)
        local = store["local", k]
        wp, lp, wm, lm, aw, al = (local[3 * i : 3 * i + 3] for i in range(6))
        f0 = al + 0.25 * (_cross(wp, lp) - _cross(wm, lm))  # the m column's force
        columns = []
        for _, param in self.body_columns[k]:
            top = np.zeros(3, dtype=object)
            bottom = np.zeros(3, dtype=object)
            if param == 0:
                bottom = f0
            elif param <= 3:  # h = m c: top −[f0]× e, bottom [α]× e + ¼([ω+]×² − [ω−]×²) e
                e = np.zeros(3)
                e[param - 1] = 1.0
                top = -_cross(f0, e)
                bottom = _cross(aw, e) + 0.25 * (
                    _cross(wp, _cross(wp, e)) - _cross(wm, _cross(wm, e))
                )
            else:  # I: top L(α) + ¼([ω+]× L(ω+) − [ω−]× L(ω−)), column param − 4
                j = param - 4
                top = _inertia_column(aw, j) + 0.25 * (
                    _cross(wp, _inertia_column(wp, j)) - _cross(wm, _inertia_column(wm, j))
                )
            fb = _matvec(Rk, bottom)
            ft = _matvec(Rk, top) + _cross(ok, fb)
            columns.append(np.concatenate([ft, fb]))
        return np.column_stack(columns)

    # ---- kinematics ----------------------------------------------------------------------

    @_quiet
    def kinematics(
        self, ops: object, q: np.ndarray, v: np.ndarray, body: int, point: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, J, J̇) of a point fixed in moving body ``body``, world frame (3, 3×n, 3×n)."""
        n = self.n
        store = self._store(ops, q)
        items = self._pose_items(q, store)
        chain = self.ancestors(body)[::-1]
        for k in chain:  # the spatial velocities at q̇ along the chain
            p = self.parent[k]
            deps = [("S", k)] + ([("V", p)] if p >= 0 else [])
            items["V", k] = (
                deps,
                lambda k=k, p=p: store["S", k] * v[k] + (store["V", p] if p >= 0 else 0.0),
            )
        point = _clean(point)
        items["x", body] = (
            [("pose", body)],
            lambda: self._o(store, body) + _matvec(self._R(store, body), point),
        )
        items["J", body] = (
            [("x", body), *(("V", k) for k in chain)],
            lambda: np.concatenate([a.ravel() for a in self._jacobians(store, body, chain)]),
        )
        store.make(items)
        J, Jd = store["J", body][: 3 * n].reshape(3, n), store["J", body][3 * n :].reshape(3, n)
        return np.array([_expr(e) for e in store["x", body]]), J, Jd

    def _jacobians(
        self, store: _Store, body: int, chain: list[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        x = store["x", body]
        Vb = store["V", body]
        x_dot = Vb[3:] + _cross(Vb[:3], x)
        J = np.empty((3, n), dtype=object)
        Jd = np.empty((3, n), dtype=object)
        J[:] = sym.Expression(0.0)
        Jd[:] = sym.Expression(0.0)
        for i in chain:
            S, Vi = store["S", i], store["V", i]
            z = S[:3] if self.revolute[i] else S[3:]
            zd = _cross(Vi[:3], z)
            if self.revolute[i]:
                r = self._o(store, i) + _matvec(self._R(store, i), self.p_CM[i])
                r_dot = Vi[3:] + _cross(Vi[:3], r)
                col = _cross(z, x - r)
                dcol = _cross(zd, x - r) + _cross(z, x_dot - r_dot)
            else:
                col, dcol = z, zd
            J[:, i] = [_expr(e) for e in col]
            Jd[:, i] = [_expr(e) for e in dcol]
        return J, Jd

    # ---- the mass matrix -----------------------------------------------------------------

    @_quiet
    def mass_matrix(self, ops: object, q: np.ndarray) -> np.ndarray:
        """M(q), n×n, at the model's (the URDF's) inertias, by composite rigid bodies."""
        n = self.n
        store = self._store(ops, q)
        items = self._pose_items(q, store)
        for k in range(n):  # Iᶜ_k = [I (6 entries), h]; its mass is a number
            items["Ic", k] = (
                [("pose", k)] + [("Ic", c) for c in self.children[k]],
                lambda k=k: (
                    self._world_inertia(store, k)
                    + sum((store["Ic", c] for c in self.children[k]), np.zeros(9))
                ),
            )
            items["U", k] = ([("Ic", k), ("S", k)], lambda k=k: self._times(store, k))
        store.make(items)
        M = np.empty((n, n), dtype=object)
        M[:] = sym.Expression(0.0)
        for j in range(n):
            U = store["U", j]
            for i in self.ancestors(j):
                M[i, j] = M[j, i] = _expr(_dot(store["S", i], U))
        return M

    def _composite_mass(self, k: int) -> float:
        return float(self.pi[k, 0]) + sum(self._composite_mass(c) for c in self.children[k])

    def _times(self, store: _Store, k: int) -> np.ndarray:
        """Iᶜ_k S_k = [I s_ω + h × s_v; m s_v − h × s_ω]."""
        Ic, S = store["Ic", k], store["S", k]
        xx, yy, zz, xy, xz, yz = Ic[:6]
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=object)
        h, sw, sv = Ic[6:], S[:3], S[3:]
        m = self._composite_mass(k)
        return np.concatenate([_matvec(inertia, sw) + _cross(h, sv), m * sv - _cross(h, sw)])

    def _world_inertia(self, store: _Store, k: int) -> np.ndarray:
        """Body k's rotational inertia about the world origin and first moment, in world
        coordinates: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz, h] with h = R h_B + m o and
        I = R I_O Rᵀ − m[o]×[o]× − [o]×[R h_B]× − [R h_B]×[o]× (the body's I_O, h_B about its
        origin, in its frame)."""
        R, o = self._R(store, k), self._o(store, k)
        m, hb = float(self.pi[k, 0]), _clean(self.pi[k, 1:4])
        Ixx, Iyy, Izz, Ixy, Ixz, Iyz = _clean(self.pi[k, 4:])
        I_O = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        T = _matmul(R, I_O.astype(object))
        Rt = R.T
        hr = _matvec(R, hb)
        # [a]×[b]× = b aᵀ − (a·b) 1
        oh, oo = _dot(o, hr), _dot(o, o)
        entries = []
        for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
            value = _dot(T[i], Rt[:, j]) - m * o[j] * o[i] - hr[i] * o[j] - o[i] * hr[j]
            if i == j:
                value = value + m * oo + 2.0 * oh
            entries.append(value)
        return np.concatenate([np.array(entries, dtype=object), hr + m * o])


def _sin_cos(e: object) -> np.ndarray:
    return np.array([sym.sin(e), sym.cos(e)], dtype=object)


def _weakrefable(ops: object) -> bool:
    try:
        weakref.ref(ops)
    except TypeError:
        return False
    return True


def _lin(c0: float, c1: float, c2: float, s: sym.Expression, c: sym.Expression) -> object:
    out: object = c0
    if c1:
        out = out + c1 * s
    if c2:
        out = out + c2 * c
    return out


def _bias(V: np.ndarray, s: np.ndarray) -> np.ndarray:
    """V ×m s = [ω × s_ω; ω × s_v + v × s_ω]."""
    w, lin = V[:3], V[3:]
    return np.concatenate([_cross(w, s[:3]), _cross(w, s[3:]) + _cross(lin, s[:3])])


def _inertia_column(w: np.ndarray, j: int) -> np.ndarray:
    """Column j of L(w), I w = L(w) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]."""
    zero: object = 0.0
    x, y, z = w
    table = (
        (x, zero, zero),
        (zero, y, zero),
        (zero, zero, z),
        (y, x, zero),
        (z, zero, x),
        (zero, z, y),
    )
    return np.array(table[j], dtype=object)
