"""Supervisory switching under the dwell-time condition of paper Theorem 1.

For consecutive closed loops A_{j−1}, A_j (ROM closed-loop matrices) and Lyapunov matrices
P_{j−1}, P_j of them:

    μ   = max(1, λ_max(P_j) / λ_min(P_{j−1}))        (paper remark after Theorem 1)
    τ_d > ln μ / ln(1/λ̄)  steps                      (Eq. (dwell), docs/readings.md §7)

**Which Lyapunov matrices.** ``certificate="lyapunov"`` takes the ones of A_jᵀ P_j A_j − P_j =
−I (:func:`aurora_flow.algorithms.lqr.lyapunov_matrix`) with λ̄ = max ρ: μ is then set by their
conditioning, not by the switch (CD player: μ ≈ 5·10¹⁰). ``certificate="tight"`` (default)
chooses them to make τ_d small: first one loop's scaled Lyapunov matrix, if it is common to both
(:func:`aurora_flow.algorithms.dwell_sdp.shared_lyapunov`: μ = 1, O(r³) at any order), else the
semidefinite program of :func:`aurora_flow.algorithms.dwell_sdp.tight_dwell` (A_iᵀP_iA_i ⪯ λ̄²P_i, V_j ≤ μ V_{j−1} and
back, λ̄ searched above max ρ), verified a posteriori. It falls back to the ``lyapunov``
certificate when the SDP finds nothing better in ``time_limit`` seconds, or when the order
exceeds ``max_order`` (an SDP costs O(r⁶)). Every switch records both, and which was enforced.

The integer dwell enforced is ⌊ln μ / ln(1/λ̄)⌋ + 1 steps (the strict inequality); this
reproduces the paper's Table "dwell" from its own λ̄ and μ (CDPlayer 0.94/1.8 → 10 steps …).
λ̄ is taken as max(ρ(A_{j−1}), ρ(A_j)): the theorem's λ̄ bounds every deployed loop, and the
interval before switch j is spent in loop j−1.

**Certified variant.** The paper's proof lets V_j = rᵀP_j r decay like λ̄^{2k}; for non-normal
A_j that is not implied by ρ(A_j) ≤ λ̄. What P_j does certify is
V_{k+1} = V_k − ‖r_k‖² ≤ γ_j V_k with γ_j = 1 − 1/λ_max(P_j), so the switched system is
exponentially stable if μ γ^{τ} < 1, i.e. τ_d > ln μ / ln(1/γ), γ = max(γ_{j−1}, γ_j) (Morse
1996; Hespanha & Morse 1999). Both bounds are computed; ``rule="paper"`` (default) enforces the
paper's, ``rule="lyapunov"`` the certified one, ``rule="none"`` neither (both recorded, every
verified redesign deployed at once: the classical baselines, which have no supervisory switching).

μ is also well defined when the ROM order changes between switches (C1 enrichment keeps the
old basis as the leading columns, so r_old embeds isometrically as [r_old; 0]); it compares the
two quadratic forms through their extreme eigenvalues.

Instability reverts immediately (emergency override of the dwell time, paper "Instability
Handling"); the dwell guarantee does not cover that switch and the event says so.

Hand-written: this supervisory bookkeeping has no library counterpart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from aurora_flow.algorithms.dwell_sdp import dwell_bound, shared_lyapunov, strict_steps, tight_dwell
from aurora_flow.algorithms.lqr import lyapunov_matrix
from aurora_flow.algorithms.metrics import spectral_radius

EventKind = Literal["deployed", "withheld", "rejected", "reverted"]
Certificate = Literal["tight", "lyapunov"]


@dataclass(frozen=True)
class DwellTime:
    """Theorem-1 quantities for one switch (``steps`` is the enforced integer dwell).

    ``certificate``: how the Lyapunov matrices were chosen ("sdp", "common_lyapunov": μ = 1, any
    switching is stable; "lyapunov": today's; "lyapunov_fallback": the SDP was asked and not
    used, ``reason`` says why). ``baseline_*``: the "lyapunov" certificate of the same switch."""

    lambda_bar: float
    mu: float
    tau_d: float
    steps: int
    gamma: float
    tau_d_certified: float
    steps_certified: int
    certificate: str = "lyapunov"
    reason: str | None = None
    baseline_lambda_bar: float | None = None
    baseline_mu: float | None = None
    baseline_tau_d: float | None = None
    baseline_steps: int | None = None
    solve_seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self.__dict__.items()}


def dwell_time(P_prev: np.ndarray, P_new: np.ndarray, lambda_bar: float) -> tuple[float, float]:
    """μ = max(1, λ_max(P_new)/λ_min(P_prev)) and the paper's bound τ_d = ln μ / ln(1/λ̄) (steps).

    Shapes: P_prev (n₁, n₁), P_new (n₂, n₂) symmetric positive definite; λ̄ in [0, 1).
    Returns (μ, τ_d); τ_d = 0 if μ = 1 or λ̄ = 0. Cost: O(n₁³ + n₂³).
    """
    if not 0.0 <= lambda_bar < 1.0:
        raise ValueError(f"lambda_bar must lie in [0, 1), got {lambda_bar}")
    lo = float(np.linalg.eigvalsh(np.asarray(P_prev, dtype=float))[0])
    hi = float(np.linalg.eigvalsh(np.asarray(P_new, dtype=float))[-1])
    if not lo > 0:
        raise ValueError("P_prev must be positive definite")
    mu = max(1.0, hi / lo)
    return mu, dwell_bound(mu, lambda_bar)


def switch_dwell(Acl_prev: np.ndarray, Acl_new: np.ndarray, *, certificate: Certificate = "lyapunov",
                 time_limit: float = 1.0, max_order: int = 30) -> DwellTime:
    """All Theorem-1 quantities for the switch Acl_prev → Acl_new (both Schur stable), with the
    Lyapunov matrices ``certificate`` says (module docstring).

    Cost: O(n³) for "lyapunov" (two Lyapunov solves, eigenvalues); "tight" adds at most
    ``time_limit`` seconds of SDPs.
    """
    P0, P1 = lyapunov_matrix(Acl_prev), lyapunov_matrix(Acl_new)
    lam = max(spectral_radius(Acl_prev), spectral_radius(Acl_new))
    mu, tau = dwell_time(P0, P1, lam)
    gamma = max(1.0 - 1.0 / float(np.linalg.eigvalsh(P)[-1]) for P in (P0, P1))
    tau_c = dwell_bound(mu, gamma)
    today = DwellTime(lam, mu, tau, strict_steps(tau), gamma, tau_c, strict_steps(tau_c), "lyapunov", None,
                      lam, mu, tau, strict_steps(tau))
    if certificate == "lyapunov":
        return today
    shared = shared_lyapunov(Acl_prev, Acl_new)
    if shared is not None:  # one quadratic function for both loops: μ = 1, any switching is stable
        rate = shared[1]
        return DwellTime(rate, 1.0, 0.0, strict_steps(0.0), rate**2, 0.0, strict_steps(0.0), "common_lyapunov",
                         None, lam, mu, tau, strict_steps(tau))
    order = max(np.shape(Acl_prev)[0], np.shape(Acl_new)[0])
    if order > max_order:
        return replace(today, certificate="lyapunov_fallback",
                       reason=f"ROM order {order} > max_order {max_order}: the SDP costs O(r⁶)")
    tight = tight_dwell(Acl_prev, Acl_new, time_limit=time_limit, P_prev=P0, P_new=P1, baseline_mu=mu,
                        baseline_lambda_bar=lam)
    if tight.method == "lyapunov_fallback":
        return replace(today, certificate="lyapunov_fallback", reason=tight.reason, solve_seconds=tight.solve_seconds)
    # the SDP's matrices certify V_{k+1} ≤ λ̄² V_k in each loop: the certified rate γ is λ̄²
    gamma_t = tight.lambda_bar**2
    tau_ct = dwell_bound(tight.mu, gamma_t)
    return DwellTime(tight.lambda_bar, tight.mu, tight.tau_d, tight.steps, gamma_t, tau_ct, strict_steps(tau_ct),
                     tight.method, tight.reason, lam, mu, tau, strict_steps(tau), tight.solve_seconds)


@dataclass(frozen=True)
class SwitchEvent:
    """One supervisory switching decision at global step ``step``."""

    kind: EventKind
    step: int
    label: str
    spectral_radius: float
    dwell: DwellTime | None = None
    earliest_step: int | None = None
    retry: bool = False
    escalate: bool = False
    emergency: bool = False
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "dwell"}
        d["dwell"] = None if self.dwell is None else self.dwell.to_dict()
        return d


@dataclass
class _Entry:
    label: str
    controller: Any
    Acl: np.ndarray
    rho: float
    deployed_at: int = 0
    dwell: DwellTime | None = field(default=None)


class SwitchSupervisor:
    """Deploys redesigned controllers only when Theorem 1's conditions allow.

    Args:
        controller: the initially deployed (verified) controller object (opaque here).
        Acl: its ROM closed-loop matrix (Schur stable).
        step: global step of the initial deployment.
        reject_at: a redesign with ρ(Acl) ≥ reject_at is rejected (Theorem 1 needs λ̄ < 1).
        max_retries: rejected redesigns tolerated before revert + escalate (paper: one retry).
        rule: "paper" (ln μ/ln(1/λ̄)), "lyapunov" (certified) or "none" (recorded, not enforced;
            see the module docstring).
        certificate, time_limit, max_order: how each switch's Lyapunov matrices are chosen
            (:func:`switch_dwell`).
    """

    def __init__(
        self,
        controller: Any,
        Acl: np.ndarray,
        *,
        step: int = 0,
        label: str = "initial",
        reject_at: float = 1.0,
        max_retries: int = 1,
        rule: Literal["paper", "lyapunov", "none"] = "paper",
        certificate: Certificate = "lyapunov",
        time_limit: float = 1.0,
        max_order: int = 30,
    ) -> None:
        if not 0.0 < reject_at <= 1.0:
            raise ValueError(f"reject_at must lie in (0, 1], got {reject_at}")
        rho = spectral_radius(np.asarray(Acl, dtype=float))
        if rho >= reject_at:
            raise ValueError(f"initial closed loop has spectral radius {rho:.6g} ≥ {reject_at}")
        self._reject_at = float(reject_at)
        self._max_retries = int(max_retries)
        self._rule = rule
        self._certificate = {"certificate": certificate, "time_limit": time_limit, "max_order": max_order}
        self._stack: list[_Entry] = [_Entry(label, controller, np.asarray(Acl, dtype=float), rho, step)]
        self._pending: tuple[_Entry, DwellTime, int] | None = None
        self._rejections = 0
        self.events: list[SwitchEvent] = []

    # ------------------------------------------------------------------ state
    @property
    def active(self) -> Any:
        """The controller currently deployed."""
        return self._stack[-1].controller

    @property
    def active_label(self) -> str:
        return self._stack[-1].label

    @property
    def last_switch_step(self) -> int:
        return self._stack[-1].deployed_at

    @property
    def has_pending(self) -> bool:
        return self._pending is not None

    def _emit(self, ev: SwitchEvent) -> SwitchEvent:
        self.events.append(ev)
        return ev

    def _enforced(self, d: DwellTime) -> int:
        return {"paper": d.steps, "lyapunov": d.steps_certified, "none": 0}[self._rule]

    # ------------------------------------------------------------------ decisions
    def propose(self, step: int, controller: Any, Acl: np.ndarray, *, label: str = "") -> SwitchEvent:
        """Offer a redesigned controller at ``step``.

        Returns ``rejected`` (ρ ≥ reject_at; ``retry`` True while retries remain), ``reverted`` with
        ``escalate`` (retries exhausted: the last verified controller stays), ``withheld`` (queued
        until ``earliest_step``; a later proposal replaces it) or ``deployed``.
        Cost: O(n³).
        """
        A = np.asarray(Acl, dtype=float)
        rho = spectral_radius(A)
        label = label or f"redesign@{step}"
        if not rho < self._reject_at:
            self._rejections += 1
            if self._rejections > self._max_retries:
                self._rejections = 0
                return self._emit(SwitchEvent(
                    "reverted", step, self.active_label, rho, escalate=True,
                    reason=f"redesign {label} rejected (ρ = {rho:.4g} ≥ {self._reject_at}) after "
                           f"{self._max_retries} retry; keeping the last verified controller"))
            return self._emit(SwitchEvent("rejected", step, label, rho, retry=True,
                                          reason=f"ρ(Acl) = {rho:.4g} ≥ {self._reject_at}"))
        self._rejections = 0
        d = switch_dwell(self._stack[-1].Acl, A, **self._certificate)
        earliest = self.last_switch_step + self._enforced(d)
        entry = _Entry(label, controller, A, rho, dwell=d)
        if step >= earliest:
            return self._deploy(step, entry, d)
        self._pending = (entry, d, earliest)
        return self._emit(SwitchEvent("withheld", step, label, rho, d, earliest,
                                      reason=f"dwell τ_d = {self._enforced(d)} steps not elapsed"))

    def poll(self, step: int) -> SwitchEvent | None:
        """Deploy the withheld controller once its dwell time has elapsed (call every step)."""
        if self._pending is None or step < self._pending[2]:
            return None
        entry, d, _ = self._pending
        return self._deploy(step, entry, d)

    def _deploy(self, step: int, entry: _Entry, d: DwellTime) -> SwitchEvent:
        self._pending = None
        entry.deployed_at = step
        self._stack.append(entry)
        reason = "Theorem 1 dwell satisfied" if self._rule != "none" else "dwell not enforced (τ_d recorded)"
        return self._emit(SwitchEvent("deployed", step, entry.label, entry.rho, d, step, reason=reason))

    def revert(self, step: int, reason: str = "instability") -> SwitchEvent:
        """Emergency: drop the active controller and any pending one, re-deploy the most recent
        earlier stable controller now (no dwell), and flag the Central Agent."""
        self._pending = None
        if len(self._stack) > 1:
            bad = self._stack.pop()
            top = self._stack[-1]
            top.deployed_at = step
            return self._emit(SwitchEvent("reverted", step, top.label, top.rho, escalate=True,
                                          emergency=True, reason=f"{reason}: dropped {bad.label}"))
        return self._emit(SwitchEvent("reverted", step, self.active_label, self._stack[-1].rho,
                                      escalate=True, emergency=True,
                                      reason=f"{reason}: no earlier controller, keeping {self.active_label}"))
