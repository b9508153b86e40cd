"""``lqr``: discrete LQR on the ROM with reference feedforward, integral action and a
steady-state Kalman filter (paper Sec. 2.2 and 3.1, Control Agent).

- Weights: Q_r = ΦᵀQ_xΦ, Q_x = diag(1/Var xᵢ) of the snapshots (paper), R = ρ I; or
  (``state_weight: output``) C_rᵀ diag(1/Var yᵢ) C_r + floor·ΦᵀQ_xΦ, which penalises what is
  tracked while the floor keeps (A_d, Q_r^{1/2}) detectable.
- Integral action: z_{k+1} = z_k + Ts Pᵀ(y_ref − C_r r_k), weight integral_weight·diag(1/Var y).
  P = I, or the DC-gain directions with σᵢ ≥ integral_rcond·σ₁ (in a weaker direction the
  model's sign is not trustworthy and an integrator destabilises the plant), or, by default when
  the DC gain has rank k < p, its range (:func:`reachable_directions`: k input directions cannot
  null p error integrals).
- Law: u_k = N_u y_ref − K_x (r̂_k − N_x y_ref) − K_z z_k, K from the DARE, [[A_d − I, B_d],
  [C_r, D_r]] [N_x; N_u] = [0; I]; clipped to the limits with the integrator frozen while
  saturated (anti-windup). r̂ is the Kalman filter's current estimate (noise sized from the data,
  :func:`~aurora_flow.algorithms.estimation.kalman_noise`), or Ψᵀx with ``estimator: projection``.
- Sinusoidal references (``reference_period``, ω = 2π/T): the DC maps are wrong there (zero for
  velocity outputs), so the feedforward solves the harmonic regulator equations (Francis 1977)
  [[e^{jωTs}I − A_d, −B_d], [C_r, D_r]] [X; U] = [0; I], with the reference phasor recovered from
  two samples; ``resonator: true`` adds a resonator at ω per output to the internal model, so
  the error at ω goes to zero despite model error.
- A nonlinear ROM (EDMDc, POD-DEIM, SINDy, …) is designed on through its linearization at the
  operating point the experiments start from (r_op = project(x₀), u = 0: inputs are deviations
  from the trim), the classical LQR-on-the-linearization; the law then works in deviations
  δy = y − h(r_op) of the outputs and their references. The Kalman filter is required there
  (the projection estimator reads Ψᵀx, which is only linear for a linear ROM).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.algorithms.estimation import kalman_noise, steady_state_kalman
from aurora_flow.algorithms.lqr import (dc_gain_directions, dlqr, internal_model, internal_model_augment,
                                        state_weight_from_snapshots, tracking_feedforward)
from aurora_flow.contracts import (Controller, ControllerPlugin, Dataset, LinearROM, PluginParams, ReducedModel,
                                   SystemMetadata)
from aurora_flow.hookspecs import hookimpl


#: numerical rank of the DC gain: directions with σᵢ below this fraction of σ₁ are unreachable
REACHABLE_RCOND = 1e-8


def reachable_directions(rom: LinearROM) -> np.ndarray | None:
    """The output directions the inputs can hold at a constant reference, when they are not all
    of them: the DC gain's range (σᵢ ≥ REACHABLE_RCOND·σ₁; its rank k ≤ min(m, r) < p with more
    outputs than inputs, or a ROM of lower order than p). Integrating the other p − k error
    directions would make the augmented pair unstabilizable — no LQR gain exists. None (every
    output) when the DC gain has full row rank or is undefined (the ROM has an integrator)."""
    try:
        directions, _ = dc_gain_directions(rom.Ad, rom.Bd, rom.Cr, rom.Dr, REACHABLE_RCOND)
    except ValueError:
        return None
    return None if directions.shape[1] == rom.Cr.shape[0] else directions


class LQRParams(PluginParams):
    rho: float = Field(default=1.0, gt=0.0, description="input weight R = ρ I")
    input_weighting: Literal["identity", "limits"] = Field(
        default="identity", description="R = ρ I (paper) or ρ diag(1/u_max²) (Bryson's rule, inputs in limit units)")
    integral: bool = True
    integral_weight: float = Field(default=10.0, gt=0.0)
    integral_rcond: float | None = Field(
        default=None, gt=0.0, lt=1.0,
        description="integrate only the error along ROM DC-gain directions with σᵢ ≥ integral_rcond·σ₁ "
                    "(None: every output, or only the DC gain's range when its rank is below p)")
    state_weight: Literal["variance", "output"] = Field(
        default="variance", description="Q_r = ΦᵀQ_xΦ, Q_x = diag(1/Var x) (paper), or "
        "C_rᵀ diag(1/Var y) C_r + state_weight_floor·ΦᵀQ_xΦ (outputs weighted)")
    state_weight_floor: float = Field(
        default=1e-3, ge=0.0, description="multiple of the variance weight added to the output weight "
                                          "(detectability of (A_d, Q_r)); state_weight: output only")
    estimator: Literal["kalman", "projection"] = "kalman"
    process_noise: float = Field(default=0.1, gt=0.0)
    measurement_noise: float = Field(default=0.1, gt=0.0)
    reference_period: float | None = Field(default=None, gt=0.0,
                                           description="period (s) of a sinusoidal reference: harmonic feedforward")
    resonator: bool = Field(default=False, description="internal model of the reference: resonator at "
                                                        "2π/reference_period per output (needs reference_period)")

    @model_validator(mode="after")
    def _resonator_needs_period(self) -> LQRParams:
        if self.resonator and self.reference_period is None:
            raise ValueError("resonator: true needs reference_period")
        return self


def harmonic_feedforward(Ad: np.ndarray, Bd: np.ndarray, Cr: np.ndarray, Dr: np.ndarray,
                         omega: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Complex steady-state maps at frequency ω: [[zI − A_d, −B_d], [C_r, D_r]] [X; U] = [0; I],
    z = e^{jωTs} (least squares / minimum norm when not square). Shapes: X (r, p), U (m, p)."""
    r, m = Bd.shape
    p = Cr.shape[0]
    z = np.exp(1j * omega * Ts)
    M = np.block([[z * np.eye(r) - Ad, -Bd], [Cr, Dr]]).astype(complex)
    rhs = np.vstack([np.zeros((r, p)), np.eye(p)]).astype(complex)
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return sol[:r], sol[r:]


def input_weight(system: SystemMetadata, m: int, weighting: str) -> np.ndarray:
    """R/ρ: I, or diag(1/u_max,j²) from the actuator limits (Bryson's rule; I without limits)."""
    if weighting == "identity" or not system.input_limits:
        return np.eye(m)
    span = np.array([max(abs(lo), abs(hi)) for lo, hi in system.input_limits], dtype=float)
    return np.diag(1.0 / span**2)


class LQRController(Controller):
    """The designed LQR (picklable); :meth:`policy` gives the runtime loop state."""

    name = "lqr"

    def __init__(self, rom: LinearROM, K: np.ndarray, P: np.ndarray, Nx: np.ndarray, Nu: np.ndarray, M: np.ndarray,
                 u_limits: tuple[np.ndarray, np.ndarray] | None, integral: bool, estimator: str, rho: float,
                 reference_period: float | None = None, resonator: bool = False,
                 integral_directions: np.ndarray | None = None,
                 operating_point: tuple[np.ndarray, np.ndarray] | None = None,
                 input_cost_share: float | None = None) -> None:
        self.Ad, self.Bd, self.Cr, self.Dr = rom.Ad, rom.Bd, rom.Cr, rom.Dr
        self.input_cost_share = input_cost_share
        #: (x_op, y_op) of a design on a nonlinear ROM's linearization (module docstring); None: linear
        self.operating_point = operating_point
        self.left_basis = rom.left_basis
        self.sample_time = rom.sample_time
        self.K, self.P, self.Nx, self.Nu, self.M = K, P, Nx, Nu, M
        self.u_limits = u_limits
        self.integral = integral
        self.resonator = resonator
        self.estimator = estimator
        self.needs_full_state = estimator == "projection"
        self.rho = rho
        r = rom.order
        self.Kx, self.Kz = K[:, :r], K[:, r:]
        self.reference_period = reference_period
        self.omega_ref = 0.0 if reference_period is None else 2.0 * np.pi / reference_period
        self.Xh = self.Uh = None
        self.integral_directions = integral_directions
        self.Aw, self.Bw = internal_model(rom.Cr.shape[0], self.sample_time, integral=integral,
                                          omega=self.omega_ref if resonator else None,
                                          directions=integral_directions)
        self.nz = self.Aw.shape[0]
        if reference_period is not None:
            self.Xh, self.Uh = harmonic_feedforward(self.Ad, self.Bd, self.Cr, self.Dr, self.omega_ref,
                                                    self.sample_time)

    def policy(self) -> LQRPolicy:
        return LQRPolicy(self)

    def closed_loop_matrix(self) -> np.ndarray:
        if self.nz:
            Aa, Ba = internal_model_augment(self.Ad, self.Bd, self.Cr, self.Aw, self.Bw)
            return Aa - Ba @ self.K
        return self.Ad - self.Bd @ self.K

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Loop broken at the plant input: plant (A_d, B_d, C_r) in series with the
        compensator y ↦ −u (filter + gains + integrator) — or K(zI − A_d)⁻¹B_d for the oracle."""
        A, B, C = self.Ad, self.Bd, self.Cr
        r, m = B.shape
        if self.needs_full_state:
            if self.nz:  # controller state z driven by −y = −C x
                AL, BL = internal_model_augment(A, B, C, self.Aw, self.Bw)
                return AL, BL, np.hstack([self.Kx, self.Kz]), np.zeros((m, m))
            return A, B, self.Kx, np.zeros((m, m))
        # compensator states: ξ = r̂⁻ (prior), z (integral). With v the loop input (plant input):
        #   r̂ = (I − M C) ξ + M y ;  −u = Kx r̂ + Kz z ;  ξ⁺ = A r̂ + B u ;  z⁺ = z − Ts y
        I_MC = np.eye(r) - self.M @ C
        Kx, Kz = self.Kx, self.Kz
        nz = self.nz
        Kz = Kz if nz else np.zeros((m, 0))
        # states [x (plant); ξ; z]
        n_tot = 2 * r + nz
        AL = np.zeros((n_tot, n_tot))
        AL[:r, :r] = A
        # ξ⁺ = A r̂ − B (Kx r̂ + Kz z) with r̂ = I_MC ξ + M C x
        AL[r:2 * r, :r] = (A - B @ Kx) @ self.M @ C
        AL[r:2 * r, r:2 * r] = (A - B @ Kx) @ I_MC
        AL[r:2 * r, 2 * r:] = -B @ Kz
        if nz:
            AL[2 * r:, :r] = -self.Bw @ C
            AL[2 * r:, 2 * r:] = self.Aw
        BL = np.vstack([B, np.zeros((r + nz, m))])
        CL = np.hstack([Kx @ self.M @ C, Kx @ I_MC, Kz])
        return AL, BL, CL, np.zeros((m, m))

    def compensator_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_K, B_K, C_K, D_K) of the output-feedback law for y_ref = 0, no saturation:
        ξ_{k+1} = A_K ξ_k + B_K y_k, u_k = C_K ξ_k + D_K y_k, with ξ = [r̂⁻; z] (Kalman prior,
        integrator). Used for the full-order closed-loop check. Not defined for the oracle
        estimator (it reads the full state, not y)."""
        if self.needs_full_state:
            raise ValueError("the projection estimator reads the full state; no output-feedback compensator")
        A, B, C = self.Ad, self.Bd, self.Cr
        r, m = B.shape
        nz = self.nz
        Kz = self.Kz if nz else np.zeros((m, 0))
        I_MC = np.eye(r) - self.M @ C
        Acl = A - B @ self.Kx
        AK = np.zeros((r + nz, r + nz))
        AK[:r, :r] = Acl @ I_MC
        AK[:r, r:] = -B @ Kz
        AK[r:, r:] = self.Aw
        BK = np.vstack([Acl @ self.M, -self.Bw])
        CK = np.hstack([-self.Kx @ I_MC, -Kz])
        DK = -self.Kx @ self.M
        return AK, BK, CK, DK

    def summary(self) -> dict[str, Any]:
        return {
            "rho": self.rho,
            "integral": self.integral,
            "integral_directions": None if self.integral_directions is None else int(self.integral_directions.shape[1]),
            "reference_period": self.reference_period,
            "resonator": self.resonator,
            "estimator": self.estimator,
            "linearized": self.operating_point is not None,
            "order": int(self.Ad.shape[0]),
            "gain_norm": float(np.linalg.norm(self.K, 2)),
            "input_cost_share": self.input_cost_share,
        }


class LQRPolicy:
    """Runtime state of :class:`LQRController` (see module docstring for the law)."""

    def __init__(self, design: LQRController) -> None:
        self.d = design
        self.prior = np.zeros(design.Ad.shape[0])
        self.r_hat = self.prior.copy()
        self.z = np.zeros(design.nz)
        self._z_before = self.z
        self.ref_prev = np.zeros(design.Cr.shape[0])

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        op = self.d.operating_point
        if x0 is None or self.d.left_basis is None:
            self.prior = np.zeros(self.d.Ad.shape[0])
        else:
            self.prior = self.d.left_basis.T @ (x0 if op is None else x0 - op[0])
        self.r_hat = self.prior.copy()
        self.z = np.zeros(self.d.nz)
        self._z_before = self.z
        self.ref_prev = np.zeros(self.d.Cr.shape[0])

    def feedforward(self, y_ref: np.ndarray, *, remember: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(r_ff, u_ff) for the current reference sample (module docstring); ``remember`` False
        leaves the harmonic feedforward's reference memory as it was."""
        d = self.d
        if d.Xh is None:
            return d.Nx @ y_ref, d.Nu @ y_ref
        theta = d.omega_ref * d.sample_time
        phasor = (y_ref * np.cos(theta) - self.ref_prev) / np.sin(theta) + 1j * y_ref
        if remember:
            self.ref_prev = np.array(y_ref, dtype=float)
        return (d.Xh @ phasor).imag, (d.Uh @ phasor).imag

    def _law(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None, *, remember: bool = True,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The unclipped law at this sample: (δy, δy_ref, r̂, u), outputs in deviations from the
        operating point; ``remember`` False leaves the feedforward's reference memory alone."""
        d = self.d
        if d.operating_point is not None:
            y, y_ref = y - d.operating_point[1], y_ref - d.operating_point[1]
        r_hat = d.left_basis.T @ x if d.needs_full_state else self.prior + d.M @ (y - d.Cr @ self.prior)
        r_ff, u_ff = self.feedforward(np.asarray(y_ref, dtype=float), remember=remember)
        u = u_ff - d.Kx @ (r_hat - r_ff)
        if d.nz:
            u = u - d.Kz @ self.z
        return y, y_ref, r_hat, u

    def align(self, u_target: np.ndarray, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None) -> None:
        """Bumpless transfer (integrator initialization): move z by the least-squares
        δz = K_z⁺ (u − u_target), so the next step's law gives the input the loop applied last
        instead of jumping to the new design's; without integral action nothing moves."""
        if self.d.nz:
            u = self._law(y, y_ref, x, remember=False)[3]
            self.z = self.z + np.linalg.lstsq(self.d.Kz, u - np.asarray(u_target, dtype=float), rcond=None)[0]

    @property
    def state_estimate(self) -> np.ndarray:
        return self.r_hat

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        d = self.d
        y, y_ref, self.r_hat, u = self._law(y, y_ref, x)
        saturated = False
        if d.u_limits is not None:
            lo, hi = d.u_limits
            clipped = np.minimum(np.maximum(u, lo), hi)
            saturated = bool((clipped != u).any())
            u = clipped
        self._z_before = self.z
        if d.nz and not saturated:
            self.z = d.Aw @ self.z + d.Bw @ (y_ref - y)
        self.prior = d.Ad @ self.r_hat + d.Bd @ u
        return u

    def applied(self, u: np.ndarray) -> None:
        """The actuators applied ``u`` instead (a limit outside the design): predict with it and,
        as under the design's own limits, do not integrate this step (conditional integration)."""
        d = self.d
        self.z = self._z_before
        self.prior = d.Ad @ self.r_hat + d.Bd @ np.asarray(u, dtype=float)


class LQR(ControllerPlugin):
    name: ClassVar[str] = "lqr"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = LQRParams
    description: ClassVar[str] = "discrete LQR on the ROM, feedforward + integral action, Kalman filter"

    def design(self, rom: ReducedModel, data: Dataset, system: SystemMetadata, params: PluginParams) -> Controller:
        from scipy.linalg import block_diag

        assert isinstance(params, LQRParams)
        X, Y = data.train.X, data.train.Y
        operating_point = None
        coords = None
        if not isinstance(rom, LinearROM):
            rom, operating_point, coords = _linearized(rom, data, params)
            Y = Y - operating_point[1]
        Qr = state_weight_from_snapshots(X, rom.basis) if rom.basis is not None else rom.Cr.T @ rom.Cr
        m, p, r = rom.Bd.shape[1], rom.Cr.shape[0], rom.order
        var_y = np.maximum(Y.var(axis=0), 1e-12 * max(float(Y.var(axis=0).max()), 1e-300))
        W_y = np.diag(1.0 / var_y)
        if params.state_weight == "output":
            Qr = rom.Cr.T @ W_y @ rom.Cr + params.state_weight_floor * Qr
            Qr = 0.5 * (Qr + Qr.T)
        R = params.rho * input_weight(system, m, params.input_weighting)
        omega = 2.0 * np.pi / params.reference_period if params.resonator else None
        directions = None
        if params.integral and params.integral_rcond is not None:
            directions, _ = dc_gain_directions(rom.Ad, rom.Bd, rom.Cr, rom.Dr, params.integral_rcond)
        elif params.integral:
            directions = reachable_directions(rom)
        Aw, Bw = internal_model(p, rom.sample_time, integral=params.integral, omega=omega, directions=directions)
        nz = Aw.shape[0]
        if nz:
            Aa, Ba = internal_model_augment(rom.Ad, rom.Bd, rom.Cr, Aw, Bw)
            # the integrator (projected on its directions), then the resonator pairs
            blocks = ([W_y if directions is None else directions.T @ W_y @ directions] if params.integral else []) + \
                ([np.diag(np.repeat(1.0 / var_y, 2))] if params.resonator else [])
            Q = np.zeros((r + nz, r + nz))
            Q[:r, :r] = Qr
            Q[r:, r:] = params.integral_weight * block_diag(*blocks)
            gain = dlqr(Aa, Ba, Q, R)
        else:
            gain = dlqr(rom.Ad, rom.Bd, Qr, R)
        Nx, Nu = tracking_feedforward(rom.Ad, rom.Bd, rom.Cr, rom.Dr)
        M = np.zeros((r, p))
        if params.estimator == "kalman":
            if coords is None:
                coords = rom.project(X) if rom.left_basis is not None else np.eye(r)
            noise = kalman_noise(coords, Y, process=params.process_noise, measurement=params.measurement_noise)
            M = steady_state_kalman(rom.Ad, rom.Cr, noise.Qw, noise.Rv).M
        limits = system.input_bounds()
        return LQRController(rom, gain.K, gain.P, Nx, Nu, M, limits, params.integral, params.estimator, params.rho,
                             params.reference_period, params.resonator, directions, operating_point,
                             input_cost_share=gain.input_cost_share)


def _linearized(rom: ReducedModel, data: Dataset,
                params: LQRParams) -> tuple[LinearROM, tuple[np.ndarray, np.ndarray], np.ndarray]:
    """(the linearization of a nonlinear ``rom`` at the operating point the experiments start
    from, (x_op, y_op), the training snapshots' coordinates relative to r_op) — module docstring."""
    if params.estimator != "kalman":
        raise ValueError(f"lqr on the nonlinear ROM {rom.method!r} needs estimator: kalman (the projection "
                         "estimator is only linear for a linear ROM)")
    x_op = np.asarray(data.train.X[:, 0], dtype=float)
    r_op = np.asarray(rom.project(x_op), dtype=float)
    m = data.train.U.shape[1]
    linear = rom.linearize(r_op, np.zeros(m))
    coords = np.asarray(rom.project(data.train.X), dtype=float) - r_op[:, None]
    return linear, (x_op, np.asarray(rom.output(r_op), dtype=float)), coords


@hookimpl
def aurora_controllers() -> list[ControllerPlugin]:
    return [LQR()]
