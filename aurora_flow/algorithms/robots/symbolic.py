"""Forward and inverse dynamics of a Pinocchio model as CasADi expressions: ABA and RNEA.

Rule: Featherstone's articulated-body algorithm in Pinocchio's local convention — spatial
vectors in joint frames, linear part first, motion m = (v, ω), force φ = (f, n); joint i with
parent λ, placement ᵢX_λ = (jointPlacements[i] · J(qᵢ))⁻¹, motion subspace Sᵢ = (0, a) for a
revolute, (a, 0) for a prismatic axis a, body inertia Yᵢ (``model.inertias[i]``), armature εᵢ:

    1. (root → leaves)  vᵢ = ᵢX_λ v_λ + Sᵢ q̇ᵢ,   cᵢ = vᵢ × Sᵢ q̇ᵢ,   Iᴬᵢ = Yᵢ,   pᴬᵢ = vᵢ ×* Yᵢ vᵢ;
    2. (leaves → root)  Uᵢ = Iᴬᵢ Sᵢ,   Dᵢ = Sᵢᵀ Uᵢ + εᵢ,   uᵢ = τᵢ − Sᵢᵀ pᴬᵢ,   Iᵃ = Iᴬᵢ − Uᵢ Uᵢᵀ/Dᵢ,
                        Iᴬ_λ += ᵢX_λᵀ Iᵃ ᵢX_λ,   pᴬ_λ += ᵢX_λᵀ (pᴬᵢ + Iᵃ cᵢ + Uᵢ uᵢ/Dᵢ);
    3. (root → leaves)  a'ᵢ = ᵢX_λ a_λ + cᵢ (a₀ = −g),   q̈ᵢ = (uᵢ − Uᵢᵀ a'ᵢ)/Dᵢ,   aᵢ = a'ᵢ + Sᵢ q̈ᵢ.

That is q̈ = (M(q) + diag ε)⁻¹ (τ − c(q, v) − g(q)), what ``pinocchio.aba`` returns (version 4:
with the armature, without ``model.damping`` and ``model.friction``, which it ignores — the
viscous damping of :mod:`.arm` enters through τ). RNEA is pass 1 with aᵢ = ᵢX_λ a_λ + Sᵢ q̈ᵢ
+ cᵢ and φᵢ = Yᵢ aᵢ + vᵢ ×* Yᵢ vᵢ, then τᵢ = Sᵢᵀ φᵢ + εᵢ q̈ᵢ, φ_λ += ᵢX_λᵀ φᵢ leaves to root
(``pinocchio.rnea``). Placements act as rotation + translation (R, p), never as 6 × 6
matrices: a motion goes to the child frame as (Rᵀ(v − p × ω), Rᵀω), a force to the parent as
(R f, R n + p × R f), and an articulated inertia [[A, B], [Bᵀ, C]] (3 × 3 blocks) to the parent
as R·Rᵀ on each block, then B − A[p]×, C + [p]×B + ([p]×B)ᵀ − [p]×A[p]× (upper triangles
only for the symmetric A, C). A joint's transform is its constant placement (R₀, p₀) composed
with a pure rotation (revolute: cos/sin entries, sparse for the axis-aligned RX/RY/RZ) or a
pure translation (prismatic: p₀ + R₀ a qᵢ); R₀ exp(qᵢ[a]×) is multiplied out only when R₀ is
dense (a URDF pose with bending frozen in), kept as two sparse rotations otherwise. Supported
joints: RX, RY, RZ, PX, PY, PZ, RevoluteUnaligned, PrismaticUnaligned (nq = nv = 1, any tree
in Pinocchio's order); any other is refused (ValueError naming the joint type).

Why by hand: the PyPI ``pin`` wheel ships no ``pinocchio.casadi`` bindings, and an NMPC needs
the expression graph, not a numeric callback, for exact first and second derivatives
(CasADi's algorithmic differentiation of this graph gives ∂q̈/∂(q, v, τ) to round-off: within
1e-13 of ``computeABADerivatives`` on the Panda models, 2e-11 on TIAGo, whose M(q) has cond ≈ 6e5).

Cost: O(n) for a chain of n joints, ≈ 500–600 SX instructions per joint (pass 2's inertia
transform dominates). SX ABA: 3.7·10³ instructions for the 7-DOF locked Panda, 1.2·10⁴ for the
21-DOF flexible Panda, 1.3·10⁴ for the 25-DOF TIAGo (``Function.n_instructions()``; RNEA about
40 % of that, the three Jacobians ≈ 8–27× the ABA); built in 30 ms / 110 ms / 100 ms. One
evaluation of the 7-DOF ABA: ≈ 23 µs in CasADi's SX virtual machine (35 µs per call from Python
with DM arguments) against 3 µs for ``pinocchio.aba``; JIT-compiled (gcc -O2) ≈ 3.4 µs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import casadi
    import pinocchio as pin

#: axis-aligned single-DOF joints: shortname → (revolute?, axis)
_ALIGNED: dict[str, tuple[bool, tuple[float, float, float]]] = {
    "JointModelRX": (True, (1.0, 0.0, 0.0)),
    "JointModelRY": (True, (0.0, 1.0, 0.0)),
    "JointModelRZ": (True, (0.0, 0.0, 1.0)),
    "JointModelPX": (False, (1.0, 0.0, 0.0)),
    "JointModelPY": (False, (0.0, 1.0, 0.0)),
    "JointModelPZ": (False, (0.0, 0.0, 1.0)),
}
#: single-DOF joints about/along an arbitrary axis (read from ``joint.extract().axis``)
_UNALIGNED: dict[str, bool] = {"JointModelRevoluteUnaligned": True, "JointModelPrismaticUnaligned": False}
#: a placement rotation with at least this many nonzero entries (more than an axis permutation
#: with round-off entries) is multiplied out with the joint rotation (see :func:`_transform`)
_DENSE = 7

Vec = Any  # a (3, 1) CasADi expression (SX / MX / DM)
Spatial = tuple[Any, Any]  # (linear, angular) parts, each (3, 1)
Blocks = tuple[Any, Any, Any]  # articulated inertia [[A, B], [Bᵀ, C]] as (A, B, C), each 3 × 3


@dataclass(frozen=True)
class _Joint:
    """What the recursions take from one Pinocchio joint (numbers only)."""

    jid: int
    parent: int
    iq: int
    iv: int
    revolute: bool
    axis: np.ndarray  # (3,), as Pinocchio stores it
    aligned: int  # index of the frame axis for RX/RY/RZ/PX/PY/PZ, −1 for an unaligned axis
    rotation: np.ndarray  # placement in the parent joint frame
    translation: np.ndarray
    mass: float
    lever: np.ndarray
    inertia: np.ndarray  # rotational inertia about the mass centre
    armature: float


def is_symbolic(x: Any) -> bool:
    """Whether ``x`` is a CasADi symbol or expression (SX, MX, DM) rather than a numpy array:
    a model's callables take this branch to build the graph an NMPC differentiates."""
    return not isinstance(x, np.ndarray) and type(x).__module__.startswith("casadi")


def _joints(model: pin.Model) -> list[_Joint]:
    """The joints 1 … njoints−1 in Pinocchio's order (parents first); ValueError for any joint
    that is not a supported single-DOF revolute or prismatic joint."""
    joints = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = joint.shortname()
        if joint.nq != 1 or joint.nv != 1 or (kind not in _ALIGNED and kind not in _UNALIGNED):
            raise ValueError(
                f"joint {model.names[jid]!r} is a {kind} (nq = {joint.nq}, nv = {joint.nv}); casadi_aba / "
                "casadi_rnea support only single-DOF joints: " + ", ".join([*_ALIGNED, *_UNALIGNED]))
        if kind in _ALIGNED:
            revolute, axis_t = _ALIGNED[kind]
            axis = np.array(axis_t)
            aligned = int(np.argmax(axis))
        else:
            revolute = _UNALIGNED[kind]
            axis = np.asarray(joint.extract().axis, dtype=float).reshape(3).copy()
            aligned = -1
        placement = model.jointPlacements[jid]
        body = model.inertias[jid]
        joints.append(_Joint(
            jid=jid, parent=int(model.parents[jid]), iq=int(joint.idx_q), iv=int(joint.idx_v),
            revolute=revolute, axis=axis, aligned=aligned,
            rotation=np.array(placement.rotation, dtype=float), translation=np.array(placement.translation, dtype=float),
            mass=float(body.mass), lever=np.array(body.lever, dtype=float),
            inertia=np.array(body.inertia, dtype=float), armature=float(model.armature[joint.idx_v])))
    return joints


# ---------------------------------------------------------------------------------------------
# 3-vector and 3 × 3 helpers (work on SX, MX and DM alike)
# ---------------------------------------------------------------------------------------------

def _dm(a: np.ndarray) -> Any:
    import casadi as ca

    return ca.DM(np.asarray(a, dtype=float))


def _skew(p: Any) -> Any:
    """[p]× of a (3, 1) expression or a numeric 3-vector."""
    import casadi as ca

    if isinstance(p, np.ndarray):
        return _dm(np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]]))
    return ca.skew(p)


def _symmetric(M: Any) -> Any:
    """The symmetric matrix with M's upper triangle (the lower one is then never computed)."""
    import casadi as ca

    return ca.triu(M) + ca.triu(M, False).T


def _cross(a: Vec, b: Vec) -> Vec:
    import casadi as ca

    return ca.cross(a, b)


def _joint_rotation(joint: _Joint, c: Any, s: Any) -> Any:
    """exp(θ[a]×) from c = cos θ, s = sin θ: the frame-axis rotations entry by entry, an
    unaligned axis by R = c I + s [a]× + (1 − c) a aᵀ (Pinocchio's formula)."""
    import casadi as ca

    if joint.aligned >= 0:
        k = joint.aligned
        i, j = (k + 1) % 3, (k + 2) % 3
        rows = [[0.0] * 3 for _ in range(3)]
        rows[k][k] = 1.0
        rows[i][i], rows[j][j] = c, c
        rows[i][j], rows[j][i] = -s, s
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])
    a = joint.axis
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    aa = np.outer(a, a)
    return ca.vertcat(*[ca.horzcat(*[(c if r == col else 0.0) + s * K[r, col] + (1.0 - c) * aa[r, col]
                                      for col in range(3)]) for r in range(3)])


# ---------------------------------------------------------------------------------------------
# rigid transforms (R, p): child coordinates → parent coordinates, x_parent = R x_child + p
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Pose:
    """A rotation (None: identity) followed by a translation (None: zero)."""

    R: Any = None
    p: Any = None

    def motion_to_child(self, m: Spatial) -> Spatial:
        """ᵢX_λ m: (Rᵀ(v − p × ω), Rᵀ ω)."""
        v, w = m
        if self.p is not None:
            v = v - _cross(self.p, w)
        if self.R is not None:
            v, w = self.R.T @ v, self.R.T @ w
        return v, w

    def force_to_parent(self, phi: Spatial) -> Spatial:
        """ᵢX_λᵀ φ: (R f, R n + p × R f)."""
        f, n = phi
        if self.R is not None:
            f, n = self.R @ f, self.R @ n
        if self.p is not None:
            n = n + _cross(self.p, f)
        return f, n

    def inertia_to_parent(self, Y: Blocks) -> Blocks:
        """ᵢX_λᵀ Y ᵢX_λ for Y = [[A, B], [Bᵀ, C]]."""
        A, B, C = Y
        if self.R is not None:
            R = self.R
            A, B, C = _symmetric(R @ A @ R.T), R @ B @ R.T, _symmetric(R @ C @ R.T)
        if self.p is not None:
            P = _skew(self.p)
            PB = P @ B
            W = A @ P
            B, C = B - W, _symmetric(C + PB + PB.T - P @ W)
        return A, B, C


@dataclass(frozen=True)
class _Transform:
    """λMᵢ = outer · inner (inner applied first to child coordinates; inner None: identity)."""

    outer: _Pose
    inner: _Pose | None = None

    def motion_to_child(self, m: Spatial) -> Spatial:
        m = self.outer.motion_to_child(m)
        return m if self.inner is None else self.inner.motion_to_child(m)

    def force_to_parent(self, phi: Spatial) -> Spatial:
        return self.outer.force_to_parent(phi if self.inner is None else self.inner.force_to_parent(phi))

    def inertia_to_parent(self, Y: Blocks) -> Blocks:
        return self.outer.inertia_to_parent(Y if self.inner is None else self.inner.inertia_to_parent(Y))


def _transform(joint: _Joint, qi: Any) -> _Transform:
    """λMᵢ = placement · J(qᵢ). Revolute: the rotation R₀ exp(qᵢ[a]×) multiplied out when the
    placement's R₀ is dense (one dense symbolic rotation is cheaper than a dense constant one
    after a sparse symbolic one), kept as two poses otherwise; prismatic: (R₀, p₀ + R₀ a qᵢ)."""
    import casadi as ca

    R0 = None if np.array_equal(joint.rotation, np.eye(3)) else _dm(joint.rotation)
    p0 = _dm(joint.translation) if np.any(joint.translation) else None
    if not joint.revolute:
        return _Transform(_Pose(R=R0, p=_dm(joint.translation) + _dm(joint.rotation @ joint.axis) * qi))
    Rj = _joint_rotation(joint, ca.cos(qi), ca.sin(qi))
    if R0 is None:
        return _Transform(_Pose(R=Rj, p=p0))
    if np.count_nonzero(joint.rotation) >= _DENSE:
        return _Transform(_Pose(R=R0 @ Rj, p=p0))
    return _Transform(_Pose(R=R0, p=p0), _Pose(R=Rj))


# ---------------------------------------------------------------------------------------------
# spatial algebra
# ---------------------------------------------------------------------------------------------

def _subspace(joint: _Joint, x: Any) -> Spatial:
    """Sᵢ x: (0, a x) revolute, (a x, 0) prismatic."""
    import casadi as ca

    ax = _dm(joint.axis) * x
    return (ca.DM(3, 1), ax) if joint.revolute else (ax, ca.DM(3, 1))


def _project(joint: _Joint, phi: Spatial) -> Any:
    """Sᵢᵀ φ."""
    a = _dm(joint.axis)
    return a.T @ (phi[1] if joint.revolute else phi[0])


def _motion_cross(m: Spatial, n: Spatial) -> Spatial:
    """m × n for motions m = (v, ω): (ω × v' + v × ω', ω × ω')."""
    v, w = m
    v2, w2 = n
    return _cross(w, v2) + _cross(v, w2), _cross(w, w2)


def _force_cross(m: Spatial, phi: Spatial) -> Spatial:
    """m ×* φ for a motion m = (v, ω), a force φ = (f, n): (ω × f, ω × n + v × f)."""
    v, w = m
    f, n = phi
    return _cross(w, f), _cross(w, n) + _cross(v, f)


def _body_inertia_times(joint: _Joint, m: Spatial) -> Spatial:
    """Yᵢ m for the rigid body (mass, c, I_c): f = mass (v − c × ω), n = I_c ω + c × f."""
    v, w = m
    c = _dm(joint.lever)
    f = joint.mass * (v - _cross(c, w))
    return f, _dm(joint.inertia) @ w + _cross(c, f)


def _body_inertia_blocks(joint: _Joint) -> Blocks:
    """Yᵢ = [[m I, −m[c]×], [m[c]×, I_c − m[c]×[c]×]]."""
    C = _skew(joint.lever).full()
    m = joint.mass
    return _dm(m * np.eye(3)), _dm(-m * C), _dm(joint.inertia - m * C @ C)


def _blocks_times(Y: Blocks, m: Spatial) -> Spatial:
    A, B, C = Y
    v, w = m
    return A @ v + B @ w, B.T @ v + C @ w


def _add(x: Spatial, y: Spatial) -> Spatial:
    return x[0] + y[0], x[1] + y[1]


def _kinematics(joints: list[_Joint], q: Any, v: Any) -> tuple[dict[int, _Transform], dict[int, Spatial],
                                                                 dict[int, Spatial]]:
    """Pass 1's kinematics: transforms λMᵢ, body velocities vᵢ and bias accelerations cᵢ."""
    X: dict[int, _Transform] = {}
    vel: dict[int, Spatial] = {}
    bias: dict[int, Spatial] = {}
    for joint in joints:
        X[joint.jid] = _transform(joint, q[joint.iq])
        vJ = _subspace(joint, v[joint.iv])
        vi = vJ if joint.parent == 0 else _add(X[joint.jid].motion_to_child(vel[joint.parent]), vJ)
        vel[joint.jid] = vi
        bias[joint.jid] = _motion_cross(vi, vJ)
    return X, vel, bias


def _gravity_acceleration(model: pin.Model) -> Spatial:
    """a₀ = −g as a spatial motion (the base's acceleration that puts gravity on every body)."""
    g = np.array(model.gravity.vector, dtype=float)
    return _dm(-g[:3]), _dm(-g[3:])


def _symbols(model: pin.Model, symbol: str, names: tuple[str, str, str]) -> tuple[Any, Any, Any]:
    import casadi as ca

    if symbol not in ("SX", "MX"):
        raise ValueError(f"symbol must be 'SX' or 'MX', got {symbol!r}")
    T = getattr(ca, symbol)
    return T.sym(names[0], model.nq, 1), T.sym(names[1], model.nv, 1), T.sym(names[2], model.nv, 1)


def aba_expression(model: pin.Model, q: Any, v: Any, tau: Any) -> Any:
    """q̈ (nv, 1) = ABA(q, v, τ) as a CasADi expression in the given symbols (see module
    docstring); ValueError for an unsupported joint."""
    import casadi as ca

    joints = _joints(model)
    X, vel, bias = _kinematics(joints, q, v)
    IA: dict[int, Blocks] = {}
    pA: dict[int, Spatial] = {}
    for joint in joints:
        IA[joint.jid] = _body_inertia_blocks(joint)
        pA[joint.jid] = _force_cross(vel[joint.jid], _body_inertia_times(joint, vel[joint.jid]))
    U: dict[int, Spatial] = {}
    Dinvs: dict[int, Any] = {}
    u: dict[int, Any] = {}
    for joint in reversed(joints):
        i = joint.jid
        A, B, C = IA[i]
        a = _dm(joint.axis)
        Ui = (B @ a, C @ a) if joint.revolute else (A @ a, B.T @ a)
        Dinv = 1.0 / (_project(joint, Ui) + joint.armature)
        ui = tau[joint.iv] - _project(joint, pA[i])
        U[i], Dinvs[i], u[i] = Ui, Dinv, ui
        if joint.parent == 0:
            continue
        UD = (Ui[0] * Dinv, Ui[1] * Dinv)
        Ia = (_symmetric(A - UD[0] @ Ui[0].T), B - UD[0] @ Ui[1].T, _symmetric(C - UD[1] @ Ui[1].T))
        pa = _add(_add(pA[i], _blocks_times(Ia, bias[i])), (UD[0] * ui, UD[1] * ui))
        Ap, Bp, Cp = IA[joint.parent]
        Ac, Bc, Cc = X[i].inertia_to_parent(Ia)
        IA[joint.parent] = (Ap + Ac, Bp + Bc, Cp + Cc)
        pA[joint.parent] = _add(pA[joint.parent], X[i].force_to_parent(pa))
    a0 = _gravity_acceleration(model)
    acc: dict[int, Spatial] = {}
    qdd: list[Any] = [None] * model.nv
    for joint in joints:
        i = joint.jid
        ai = _add(X[i].motion_to_child(a0 if joint.parent == 0 else acc[joint.parent]), bias[i])
        qdd_i = (u[i] - (U[i][0].T @ ai[0] + U[i][1].T @ ai[1])) * Dinvs[i]
        qdd[joint.iv] = qdd_i
        acc[i] = _add(ai, _subspace(joint, qdd_i))
    return ca.vertcat(*qdd)


def rnea_expression(model: pin.Model, q: Any, v: Any, a: Any) -> Any:
    """τ (nv, 1) = RNEA(q, v, a) = M(q) a + c(q, v) + g(q) (+ armature · a, as Pinocchio) as a
    CasADi expression in the given symbols; ValueError for an unsupported joint."""
    import casadi as ca

    joints = _joints(model)
    X, vel, bias = _kinematics(joints, q, v)
    a0 = _gravity_acceleration(model)
    acc: dict[int, Spatial] = {}
    force: dict[int, Spatial] = {}
    for joint in joints:
        i = joint.jid
        parent_acc = a0 if joint.parent == 0 else acc[joint.parent]
        acc[i] = _add(_add(X[i].motion_to_child(parent_acc), _subspace(joint, a[joint.iv])), bias[i])
        force[i] = _add(_body_inertia_times(joint, acc[i]),
                        _force_cross(vel[i], _body_inertia_times(joint, vel[i])))
    tau: list[Any] = [None] * model.nv
    for joint in reversed(joints):
        i = joint.jid
        tau[joint.iv] = _project(joint, force[i]) + joint.armature * a[joint.iv]
        if joint.parent != 0:
            force[joint.parent] = _add(force[joint.parent], X[i].force_to_parent(force[i]))
    return ca.vertcat(*tau)


def casadi_aba(model: pin.Model, symbol: str = "SX") -> casadi.Function:
    """CasADi Function ``aba``: (q (nq, 1), v (nv, 1), tau (nv, 1)) ↦ qdd (nv, 1), equal to
    ``pinocchio.aba(model, data, q, v, tau)`` (gravity, armature; damping and friction are
    ignored, as Pinocchio's ABA ignores them). ``symbol`` "SX" (scalar graph, fastest to
    evaluate) or "MX". ValueError for a joint other than RX/RY/RZ/PX/PY/PZ/Revolute- or
    PrismaticUnaligned."""
    import casadi as ca

    q, v, tau = _symbols(model, symbol, ("q", "v", "tau"))
    return ca.Function("aba", [q, v, tau], [aba_expression(model, q, v, tau)], ["q", "v", "tau"], ["qdd"])


def casadi_rnea(model: pin.Model, symbol: str = "SX") -> casadi.Function:
    """CasADi Function ``rnea``: (q (nq, 1), v (nv, 1), a (nv, 1)) ↦ tau (nv, 1), equal to
    ``pinocchio.rnea(model, data, q, v, a)``; same joints and ``symbol`` as :func:`casadi_aba`."""
    import casadi as ca

    q, v, a = _symbols(model, symbol, ("q", "v", "a"))
    return ca.Function("rnea", [q, v, a], [rnea_expression(model, q, v, a)], ["q", "v", "a"], ["tau"])
