"""``linear_mpc``: condensed linear MPC on the ROM with hard input limits, soft output bounds,
offset-free tracking through an output-disturbance estimate, and an LQR fallback (paper
Sec. 2.2 and 3.1, Control Agent; solver :class:`aurora_flow.algorithms.mpc.LinearMPC`).

Weights as in ``lqr``: Q = ΦᵀQ_xΦ with Q_x = diag(1/Var(xᵢ)) from the Data stage's snapshots,
R = ρ I, terminal cost P∞ from the DARE of (A_d, B_d, Q, R); the fallback gain is the LQR gain
K of the same DARE. Horizons: Np = ⌈3 τ_dom / Ts⌉ (τ_dom = ``SystemMetadata.dominant_time_constant``),
capped at ``max_horizon`` (default 60: the condensed QP grows as Np² and heat-type systems
sampled at τ_dom/50 would otherwise give Np = 150), Nc = ⌈Np/3⌉ (move blocking); both can be set.

Disturbance model (``disturbance: output``, default): y = C_r r + d with a constant d,
d_{k+1} = d_k. With ``estimator: kalman`` the steady-state Kalman filter is designed on the
augmented model (A_d ⊕ I, [B_d; 0], [C_r, I]) — detectable because A_d has no eigenvalue 1 —
with the ``lqr`` noise covariances plus (``disturbance_noise``·RMS(y))²·I for d. At a steady
state of that filter the innovation is zero, which makes the loop offset-free when the
constraints are inactive (Pannocchia & Rawlings, AIChE J. 49 (2003), offset-free MPC). With
``estimator: projection`` (oracle r̂ = Ψᵀx) the estimate is d̂ = y − C_r r̂, which removes the
projection's output error but is not offset-free under model error. ``disturbance: none``: d̂ = 0.

Per step: targets from the steady-state maps of ``tracking_feedforward``,
r_ss = N_x (y_ref − d̂), u_ss = N_u (y_ref − d̂); then the QP is solved on the augmented model
s = [r; d] (d constant over the horizon, weight zero on it), so that the soft bounds
``y_min`` ≤ C_r r_i + d̂ ≤ ``y_max`` (``slack_weight``) apply to the predicted *measured* output,
at every prediction step i = 1..Np or, with ``constraint_horizon`` N_y, at i ∈ {1..N_y} ∪ {Np}
(:func:`aurora_flow.algorithms.mpc.output_constraint_steps`).
Mapped state bounds ``x_min`` ≤ x_j ≈ (Φ r_i)_j ≤ ``x_max`` for the full-state components
j ∈ ``state_indices`` (paper: "mapped state constraints Φr ∈ X") are soft rows of the same kind:
the rows Φ[j, :] of the ROM's lifting basis stacked under C_r (the output disturbance d̂ does not
enter them). Input limits from ``SystemMetadata.input_limits`` are hard. The QP is solved by DAQP's dual
active-set method, warm-started from the previous step's active set (``backend: auto`` or
``daqp``); ``backend: direct`` solves it with Clarabel on a working set of soft output rows,
``backend: cvxpy`` as the full QP through cvxpy (:mod:`aurora_flow.algorithms.mpc`). A solver error or non-optimal
status gives u = clip(u_ss − K (r̂ − r_ss)) and an event in ``LinearMPC.events``
(exposed as ``policy.events``).

Verification matrices: without active constraints, with Nc = Np and the P∞ terminal cost the
MPC law is exactly u = u_ss − K (r̂ − r_ss) (LQR), so ``closed_loop_matrix`` is A_d − B_d K and
``loop_state_space`` is that law with its filter: u = −[K, N_u + K N_x] [r̂; d̂] (y_ref = 0) on
the augmented filter (:func:`aurora_flow.algorithms.margins.filter_loop_state_space`). With
move blocking (Nc < Np) the unconstrained law differs slightly from LQR; these matrices are then
the LQR approximation of it.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.estimation import kalman_noise, steady_state_kalman
from aurora_flow.algorithms.lqr import dlqr, state_weight_from_snapshots, tracking_feedforward
from aurora_flow.algorithms.margins import filter_loop_state_space
from aurora_flow.algorithms.metrics import solve_stats
from aurora_flow.algorithms.mpc import LinearMPC, SharedSolver, horizons
from aurora_flow.contracts import Controller, ControllerPlugin, Dataset, LinearROM, PluginParams, SystemMetadata
from aurora_flow.hookspecs import hookimpl

Bound = float | list[float] | None


class LinearMPCParams(PluginParams):
    rho: float = Field(default=1.0, gt=0.0, description="input weight R = ρ I")
    horizon: int | None = Field(default=None, ge=1, description="Np; default ⌈3 τ_dom/Ts⌉ capped at max_horizon")
    control_horizon: int | None = Field(default=None, ge=1, description="Nc ≤ Np; default ⌈Np/3⌉")
    max_horizon: int = Field(default=60, ge=1, description="cap on the default Np")
    estimator: Literal["kalman", "projection"] = "kalman"
    process_noise: float = Field(default=0.1, gt=0.0)
    measurement_noise: float = Field(default=0.1, gt=0.0)
    disturbance: Literal["output", "none"] = "output"
    disturbance_noise: float = Field(default=0.1, gt=0.0, description="std of d's random walk, × RMS(y)")
    y_min: Bound = Field(default=None, description="soft lower output bound (scalar or one per output)")
    y_max: Bound = Field(default=None, description="soft upper output bound (scalar or one per output)")
    state_indices: list[int] | None = Field(default=None, min_length=1, description="full-state components j "
                                            "with soft bounds x_min ≤ (Φ r)_j ≤ x_max (needs a ROM with a basis Φ)")
    x_min: Bound = Field(default=None, description="soft lower bound of the mapped states (scalar or one per index)")
    x_max: Bound = Field(default=None, description="soft upper bound of the mapped states (scalar or one per index)")
    slack_weight: float = Field(default=1e4, gt=0.0)
    constraint_horizon: int | None = Field(
        default=None, ge=1,
        description="N_y ≤ Np: soft output bounds only at prediction steps 1..N_y and Np (constraint "
        "horizon, e.g. N_y = Nc: where the input still moves); default: every step 1..Np. Speeds up the "
        "full-QP cvxpy backend (rows 2·q·Np → 2·q·(N_y+1)); the direct path's cost follows the active rows")
    backend: Literal["auto", "daqp", "direct", "cvxpy"] = "auto"


def _bound(value: Bound, p: int, what: str = "output bound") -> np.ndarray | None:
    if value is None:
        return None
    b = np.asarray(value, dtype=float).ravel()
    if b.size not in (1, p):
        raise ValueError(f"{what} needs 1 or {p} entries, got {b.size}")
    return np.broadcast_to(b, (p,)).copy()


class LinearMPCController(SharedSolver, Controller):
    """The designed MPC (picklable data only); each policy gets the QP solver (:class:`SharedSolver`)."""

    name = "linear_mpc"

    def __init__(self, rom: LinearROM, Q: np.ndarray, R: np.ndarray, K: np.ndarray, P: np.ndarray,
                 Nx: np.ndarray, Nu: np.ndarray, M: np.ndarray, u_limits: tuple[np.ndarray, np.ndarray] | None,
                 params: LinearMPCParams, Np: int, Nc: int, Np_paper: int) -> None:
        self.Ad, self.Bd, self.Cr = rom.Ad, rom.Bd, rom.Cr
        self.left_basis = rom.left_basis
        self.sample_time = rom.sample_time
        self.Q, self.R, self.K, self.P, self.Nx, self.Nu = Q, R, K, P, Nx, Nu
        self.M = M  # (r + p, p) augmented filter gain (disturbance rows zero without a disturbance model)
        self.u_limits = u_limits
        self.params = params
        self.Np, self.Nc, self.Np_paper = Np, Nc, Np_paper
        self.estimator = params.estimator
        self.needs_full_state = params.estimator == "projection"
        p = self.Cr.shape[0]
        self.y_min, self.y_max = _bound(params.y_min, p), _bound(params.y_max, p)
        self.S_x = None  # (j, r) rows Φ[state_indices] of the mapped state bounds
        self.x_min = self.x_max = None
        if params.state_indices is not None and (params.x_min is not None or params.x_max is not None):
            if rom.basis is None:
                raise ValueError(f"state bounds need a ROM with a lifting basis Φ ({rom.method} has none)")
            idx = np.asarray(params.state_indices, dtype=int)
            if idx.min() < 0 or idx.max() >= rom.basis.shape[0]:
                raise ValueError(f"state_indices must lie in [0, {rom.basis.shape[0]}), got {params.state_indices}")
            self.S_x = np.asarray(rom.basis[idx, :], dtype=float)
            self.x_min, self.x_max = (_bound(params.x_min, idx.size, "state bound"),
                                      _bound(params.x_max, idx.size, "state bound"))

    def augmented_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_d ⊕ I_p, [B_d; 0], [C_r, I_p]): the ROM with a constant output disturbance."""
        import scipy.linalg as sla

        r, m = self.Bd.shape
        p = self.Cr.shape[0]
        return (sla.block_diag(self.Ad, np.eye(p)), np.vstack([self.Bd, np.zeros((p, m))]),
                np.hstack([self.Cr, np.eye(p)]))

    def make_solver(self) -> LinearMPC:
        """A fresh :class:`LinearMPC` on the augmented model (see module docstring)."""
        import scipy.linalg as sla

        r, m = self.Bd.shape
        p = self.Cr.shape[0]
        Aa, Ba, Ca = self.augmented_model()
        rows, row_lo, row_hi = [], [], []
        if self.y_min is not None or self.y_max is not None:
            rows.append(Ca)
            row_lo.append(self.y_min if self.y_min is not None else np.full(p, -np.inf))
            row_hi.append(self.y_max if self.y_max is not None else np.full(p, np.inf))
        if self.S_x is not None:
            j = self.S_x.shape[0]
            rows.append(np.hstack([self.S_x, np.zeros((j, p))]))
            row_lo.append(self.x_min if self.x_min is not None else np.full(j, -np.inf))
            row_hi.append(self.x_max if self.x_max is not None else np.full(j, np.inf))
        lo, hi = self.u_limits if self.u_limits is not None else (None, None)
        return LinearMPC(
            Aa, Ba, sla.block_diag(self.Q, np.zeros((p, p))), self.R, Np=self.Np, Nc=self.Nc,
            u_min=lo, u_max=hi, P_terminal=sla.block_diag(self.P, np.zeros((p, p))),
            K_fallback=np.hstack([self.K, np.zeros((m, p))]),
            output_matrix=np.vstack(rows) if rows else None, y_min=np.concatenate(row_lo) if rows else None,
            y_max=np.concatenate(row_hi) if rows else None,
            slack_weight=self.params.slack_weight, backend=self.params.backend,
            constraint_horizon=self.params.constraint_horizon,
        )  # fmt: skip

    def policy(self) -> LinearMPCPolicy:
        return LinearMPCPolicy(self)

    def closed_loop_matrix(self) -> np.ndarray:
        """A_d − B_d K: the unconstrained MPC (Nc = Np, terminal P∞) equals LQR."""
        return self.Ad - self.Bd @ self.K

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Unconstrained law u = −[K, N_u + K N_x][r̂; d̂] with its filter, broken at the plant input."""
        if self.needs_full_state:  # r̂ = Ψᵀx exact on the ROM, d̂ = y − C r̂ = 0 there
            return self.Ad, self.Bd, self.K, np.zeros((self.Bd.shape[1],) * 2)
        r = self.Ad.shape[0]
        if self.params.disturbance == "none":
            return filter_loop_state_space(self.Ad, self.Bd, self.Cr, self.K, self.M[:r])
        Aa, Ba, Ca = self.augmented_model()
        K_aug = np.hstack([self.K, self.Nu + self.K @ self.Nx])
        return filter_loop_state_space(self.Ad, self.Bd, self.Cr, K_aug, self.M, A_est=Aa, B_est=Ba, C_est=Ca)

    def summary(self) -> dict[str, Any]:
        return {
            "rho": self.params.rho,
            "horizon": self.Np,
            "control_horizon": self.Nc,
            "horizon_paper": self.Np_paper,
            "horizon_capped": self.Np < self.Np_paper and self.params.horizon is None,
            "estimator": self.estimator,
            "disturbance": self.params.disturbance,
            "output_bounds": self.y_min is not None or self.y_max is not None,
            "state_bounds": 0 if self.S_x is None else int(self.S_x.shape[0]),
            "constraint_horizon": self.params.constraint_horizon or self.Np,
            "backend": self.params.backend,
            "order": int(self.Ad.shape[0]),
            "fallback_gain_norm": float(np.linalg.norm(self.K, 2)),
        }


class LinearMPCPolicy:
    """Runtime state: augmented filter prior, the QP solver (its ``events`` log fallbacks)."""

    def __init__(self, design: LinearMPCController) -> None:
        self.d = design
        self.mpc = design.solver()
        self.solve_seconds: list[float] = []
        self.reset(np.zeros(design.Cr.shape[0]))

    @property
    def events(self) -> list[dict]:
        return self.mpc.events

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        r, p = self.d.Ad.shape[0], self.d.Cr.shape[0]
        self.prior = np.zeros(r + p)
        if x0 is not None:
            self.prior[:r] = self.d.left_basis.T @ x0
        self.s_hat = self.prior.copy()

    @property
    def state_estimate(self) -> np.ndarray:
        return self.s_hat[: self.d.Ad.shape[0]]

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        d = self.d
        r = d.Ad.shape[0]
        Aa, Ba, Ca = d.augmented_model()
        if d.needs_full_state:
            r_hat = d.left_basis.T @ x
            d_hat = y - d.Cr @ r_hat if d.params.disturbance == "output" else np.zeros_like(y)
            self.s_hat = np.concatenate([r_hat, d_hat])
        else:
            self.s_hat = self.prior + d.M @ (y - Ca @ self.prior)
        r_hat, d_hat = self.s_hat[:r], self.s_hat[r:]
        target = np.asarray(y_ref, dtype=float) - d_hat
        r_ss, u_ss = d.Nx @ target, d.Nu @ target
        u = self.mpc.solve(self.s_hat, np.concatenate([r_ss, d_hat]), u_ss)
        self.solve_seconds.append(self.mpc.last_solve_seconds)
        self.prior = Aa @ self.s_hat + Ba @ u
        return u

    def applied(self, u: np.ndarray) -> None:
        """The actuators applied ``u`` instead (a limit outside the design): predict with it."""
        Aa, Ba, _ = self.d.augmented_model()
        self.prior = Aa @ self.s_hat + Ba @ np.asarray(u, dtype=float)

    def stats(self) -> dict[str, Any]:
        """Solve time per step (median, p95, ms) and the solver's fallbacks, for the run report."""
        return solve_stats(self.solve_seconds, len(self.events))


class LinearMPCPlugin(ControllerPlugin):
    name: ClassVar[str] = "linear_mpc"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = LinearMPCParams
    description: ClassVar[str] = "condensed linear MPC on the ROM: hard input box, soft output and mapped state bounds, " \
                                 "offset-free output-disturbance estimate, LQR fallback"

    def design(self, rom: LinearROM, data: Dataset, system: SystemMetadata, params: PluginParams) -> Controller:
        import scipy.linalg as sla

        assert isinstance(params, LinearMPCParams)
        if not isinstance(rom, LinearROM):
            raise TypeError(f"linear_mpc designs on a linear ROM (A_d, B_d); ROM {rom.method!r} is nonlinear "
                            "(use nonlinear_mpc, or a linear ROM method)")
        X, Y = data.train.X, data.train.Y
        Q = state_weight_from_snapshots(X, rom.basis) if rom.basis is not None else rom.Cr.T @ rom.Cr
        m, p, r = rom.Bd.shape[1], rom.Cr.shape[0], rom.order
        R = params.rho * np.eye(m)
        gain = dlqr(rom.Ad, rom.Bd, Q, R)
        Nx, Nu = tracking_feedforward(rom.Ad, rom.Bd, rom.Cr, rom.Dr)

        Np_paper, _ = horizons(system.dominant_time_constant, rom.sample_time)
        Np = params.horizon or min(Np_paper, params.max_horizon)
        Nc = params.control_horizon or -(-Np // 3)
        if Nc > Np:
            raise ValueError(f"control_horizon {Nc} exceeds horizon {Np}")
        if params.constraint_horizon is not None and params.constraint_horizon > Np:
            raise ValueError(f"constraint_horizon {params.constraint_horizon} exceeds horizon {Np}")

        M = np.zeros((r + p, p))
        if params.estimator == "kalman":
            coords = rom.project(X) if rom.left_basis is not None else np.eye(r)
            output = params.disturbance == "output"
            noise = kalman_noise(coords, Y, process=params.process_noise, measurement=params.measurement_noise,
                                 disturbance=params.disturbance_noise if output else None)
            if output:
                Aa = sla.block_diag(rom.Ad, np.eye(p))
                Ca = np.hstack([rom.Cr, np.eye(p)])
                M = steady_state_kalman(Aa, Ca, sla.block_diag(noise.Qw, noise.Qd), noise.Rv).M
            else:
                M[:r] = steady_state_kalman(rom.Ad, rom.Cr, noise.Qw, noise.Rv).M
        limits = system.input_bounds()
        return LinearMPCController(rom, np.asarray(Q), R, gain.K, gain.P, Nx, Nu, M, limits, params, Np, Nc, Np_paper)


@hookimpl
def aurora_controllers() -> list[ControllerPlugin]:
    return [LinearMPCPlugin()]
