"""Theorem-1 switching: μ and τ_d formulas, dwell-time withholding, rejection/retry/revert."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aurora_flow.algorithms.dwell_sdp import dwell_bound, strict_steps
from aurora_flow.algorithms.lqr import lyapunov_matrix
from aurora_flow.supervision import SwitchSupervisor, dwell_time, switch_dwell


def test_mu_and_tau_on_known_matrices() -> None:
    mu, tau = dwell_time(2.0 * np.eye(3), np.diag([3.0, 6.0]), 0.9)
    assert mu == pytest.approx(3.0)
    assert tau == pytest.approx(math.log(3.0) / math.log(1 / 0.9))
    assert dwell_time(np.eye(2), 0.5 * np.eye(2), 0.9) == (1.0, 0.0)  # μ clipped at 1
    with pytest.raises(ValueError):
        dwell_time(np.eye(2), np.eye(2), 1.0)


@pytest.mark.parametrize(("lam", "mu", "steps"), [(0.94, 1.8, 10), (0.91, 2.1, 8), (0.96, 3.2, 29), (0.97, 4.1, 47)])
def test_integer_dwell_reproduces_paper_table(lam: float, mu: float, steps: int) -> None:
    """Paper Table "dwell": (λ̄, μ) → τ_d steps, the least integer > ln μ / ln(1/λ̄).

    Through the library three ways: the bound itself, :func:`dwell_time` on P_prev = I,
    P_new = μ I, and :func:`switch_dwell` on Acl_prev = a I, Acl_new = λ̄ I with
    a² = 1 − μ(1 − λ̄²), so that P = I/(1 − a²) gives exactly this μ and λ̄."""
    assert strict_steps(dwell_bound(mu, lam)) == steps
    mu_got, tau = dwell_time(np.eye(2), mu * np.eye(2), lam)
    assert mu_got == pytest.approx(mu) and strict_steps(tau) == steps
    a = math.sqrt(1.0 - mu * (1.0 - lam**2))
    d = switch_dwell(a * np.eye(2), lam * np.eye(2), certificate="lyapunov")
    assert d.lambda_bar == pytest.approx(lam) and d.mu == pytest.approx(mu) and d.steps == steps


def test_integer_dwell_is_strictly_above_the_bound() -> None:
    """τ_d > bound is strict: an integral bound needs one more step; no bound needs one step."""
    assert strict_steps(3.0) == 4 and strict_steps(2.999) == 3
    assert strict_steps(dwell_bound(1.0, 0.9)) == 1  # μ = 1: ln μ = 0


#: Theorem-1 pair whose OLD loop is the slower one. Diagonal loops: P = diag(1/(1 − a_i²)) solves
#: AᵀPA − P = −I. λ_min(P_prev) = 1/(1 − 0.6²) = 1/0.64, λ_max(P_new) = 1/(1 − 0.8²) = 1/0.36.
SLOW_OLD = np.diag([0.95, 0.6])
FAST_NEW = np.diag([0.8, 0.5])
LAM_BAR = 0.95  # max(ρ(A_prev) = 0.95, ρ(A_new) = 0.8): the old loop sets it
MU = 0.64 / 0.36  # = 16/9
TAU_D = math.log(16 / 9) / math.log(1 / 0.95)  # = 11.217…
STEPS = 12  # ⌊11.217⌋ + 1; λ̄ from the new loop alone would give ⌊2.578⌋ + 1 = 3


def test_theorem1_quantities_when_the_old_loop_is_slower() -> None:
    """λ̄ = max(ρ(A_prev), ρ(A_new)) (the interval before the switch runs in the old loop),
    μ = max(1, λ_max(P_new)/λ_min(P_prev)), τ_d = ln μ / ln(1/λ̄), steps = ⌊τ_d⌋ + 1;
    γ = max over both loops of 1 − 1/λ_max(P) = 1 − (1 − 0.95²)."""
    d = switch_dwell(SLOW_OLD, FAST_NEW, certificate="lyapunov")
    assert d.certificate == "lyapunov"
    assert d.lambda_bar == pytest.approx(LAM_BAR, rel=1e-12)
    assert d.mu == pytest.approx(MU, rel=1e-10)
    assert d.tau_d == pytest.approx(TAU_D, rel=1e-9)
    assert d.steps == STEPS
    assert d.gamma == pytest.approx(0.95**2, rel=1e-10)


def test_withheld_switch_deploys_exactly_at_the_dwell_when_the_old_loop_is_slower() -> None:
    """A proposal before last_switch_step + steps is withheld; poll deploys it at that step, not
    one earlier; a proposal made at that step deploys at once."""
    sup = SwitchSupervisor("K0", SLOW_OLD, step=100, certificate="lyapunov")
    ev = sup.propose(103, "K1", FAST_NEW)
    assert ev.kind == "withheld" and ev.earliest_step == 100 + STEPS and ev.dwell.steps == STEPS
    for k in range(103, 100 + STEPS):
        assert sup.poll(k) is None and sup.active == "K0" and sup.has_pending
    dep = sup.poll(100 + STEPS)
    assert dep is not None and dep.kind == "deployed" and dep.step == 100 + STEPS
    assert sup.active == "K1" and sup.last_switch_step == 100 + STEPS and not sup.has_pending
    assert sup.poll(100 + STEPS + 1) is None  # deployed once
    assert [e.kind for e in sup.events] == ["withheld", "deployed"]

    early = SwitchSupervisor("K0", SLOW_OLD, step=100, certificate="lyapunov")
    assert early.propose(100 + STEPS - 1, "K1", FAST_NEW).kind == "withheld"
    on_time = SwitchSupervisor("K0", SLOW_OLD, step=100, certificate="lyapunov")
    assert on_time.propose(100 + STEPS, "K1", FAST_NEW).kind == "deployed" and on_time.active == "K1"


def test_a_later_proposal_replaces_the_withheld_one_and_revert_drops_it() -> None:
    """The newest withheld redesign is the one deployed, at its own dwell from the active loop's
    deployment (A_new = diag(0.85, 0.5): μ = 0.64/(1 − 0.85²), ⌊16.29⌋ + 1 = 17 steps); an
    emergency revert drops whatever is pending."""
    sup = SwitchSupervisor("K0", SLOW_OLD, step=100, certificate="lyapunov")
    assert sup.propose(103, "K1", FAST_NEW, label="first").earliest_step == 100 + STEPS
    ev = sup.propose(105, "K2", np.diag([0.85, 0.5]), label="second")
    assert ev.kind == "withheld" and ev.earliest_step == 100 + 17
    assert ev.dwell.mu == pytest.approx(0.64 / (1 - 0.85**2), rel=1e-10)
    for k in range(105, 117):
        assert sup.poll(k) is None and sup.active == "K0"  # K1's earlier deadline no longer applies
    dep = sup.poll(117)
    assert dep is not None and dep.label == "second" and sup.active == "K2"
    assert [(e.kind, e.label) for e in sup.events] == [("withheld", "first"), ("withheld", "second"),
                                                       ("deployed", "second")]

    sup = SwitchSupervisor("K0", SLOW_OLD, step=100, certificate="lyapunov")
    sup.propose(103, "K1", FAST_NEW)
    rev = sup.revert(104)
    assert rev.kind == "reverted" and rev.emergency and not sup.has_pending
    assert sup.poll(100 + STEPS) is None and sup.poll(10_000) is None and sup.active == "K0"


def test_switch_dwell_on_scaled_identity_loops() -> None:
    # P = I/(1 − a²) for Acl = a I: μ = (1 − 0.9²)/(1 − 0.95²), λ̄ = 0.95
    d = switch_dwell(0.9 * np.eye(3), 0.95 * np.eye(3))
    assert d.lambda_bar == pytest.approx(0.95)
    assert d.mu == pytest.approx((1 - 0.81) / (1 - 0.9025))
    assert d.tau_d == pytest.approx(math.log(d.mu) / math.log(1 / 0.95))
    assert d.steps == math.floor(d.tau_d) + 1
    assert d.gamma == pytest.approx(1 - (1 - 0.9025))  # 1 − 1/λ_max(P_new)


def test_too_fast_switch_is_withheld_until_dwell_elapses() -> None:
    A0, A1 = 0.9 * np.eye(2), np.array([[0.95, 0.3], [0.0, 0.5]])
    sup = SwitchSupervisor("K0", A0, step=100)
    ev = sup.propose(103, "K1", A1)
    d = switch_dwell(A0, A1)
    assert ev.kind == "withheld" and ev.earliest_step == 100 + d.steps and d.steps > 3
    assert sup.active == "K0"
    for k in range(104, ev.earliest_step):
        assert sup.poll(k) is None and sup.active == "K0"
    dep = sup.poll(ev.earliest_step)
    assert dep is not None and dep.kind == "deployed" and sup.active == "K1"
    assert sup.last_switch_step == ev.earliest_step
    # a proposal after the dwell deploys immediately
    later = ev.earliest_step + switch_dwell(A1, A0).steps
    assert sup.propose(later, "K2", A0).kind == "deployed"
    # run.json's record of a switch carries its certificate (the dwell table reads it from there)
    record = dep.to_dict()
    assert record["dwell"] == d.to_dict() and record["dwell"]["steps"] == d.steps
    assert record["kind"] == "deployed" and record["step"] == ev.earliest_step


def test_dwell_enforced_switching_is_stable_where_fast_switching_diverges() -> None:
    """Two Schur-stable non-normal loops whose every-step alternation is unstable; alternating
    only after the certified dwell keeps the switched system exponentially stable."""
    A1 = np.array([[0.6, 2.0], [0.0, 0.6]])
    A2 = A1.T.copy()
    assert max(abs(np.linalg.eigvals(A2 @ A1))) > 1.0  # fast switching diverges
    d12, d21 = switch_dwell(A1, A2), switch_dwell(A2, A1)
    tau = max(d12.steps_certified, d21.steps_certified)
    cycle = np.linalg.matrix_power(A2, tau) @ np.linalg.matrix_power(A1, tau)
    assert max(abs(np.linalg.eigvals(cycle))) < 1.0
    # and the Lyapunov bound behind it: V_2 after the cycle ≤ μ γ^τ V_1 < V_1
    P1, P2 = lyapunov_matrix(A1), lyapunov_matrix(A2)
    assert d12.mu * d12.gamma ** d12.steps_certified < 1.0
    assert d12.mu == pytest.approx(max(1.0, np.linalg.eigvalsh(P2)[-1] / np.linalg.eigvalsh(P1)[0]))
    sup = SwitchSupervisor("K1", A1, rule="lyapunov")
    ev = sup.propose(1, "K2", A2)
    assert ev.kind == "withheld" and ev.earliest_step == d12.steps_certified


def test_unstable_redesign_rejected_retried_then_reverted_with_escalation() -> None:
    sup = SwitchSupervisor("K0", 0.5 * np.eye(2))
    bad = np.diag([1.01, 0.2])
    e1 = sup.propose(10, "bad1", bad)
    assert e1.kind == "rejected" and e1.retry and not e1.escalate
    e2 = sup.propose(20, "bad2", bad)
    assert e2.kind == "reverted" and e2.escalate and sup.active == "K0"
    # a good redesign after that is accepted normally
    assert sup.propose(1000, "K1", 0.6 * np.eye(2)).kind == "deployed"


def test_revert_on_instability_restores_previous_controller_immediately() -> None:
    sup = SwitchSupervisor("K0", 0.5 * np.eye(2))
    sup.propose(100, "K1", 0.6 * np.eye(2))
    assert sup.active == "K1"
    sup.propose(101, "K2", 0.9 * np.eye(2))  # withheld
    ev = sup.revert(102)
    assert ev.kind == "reverted" and ev.emergency and ev.escalate and sup.active == "K0"
    assert not sup.has_pending and sup.poll(10_000) is None
    ev2 = sup.revert(103)
    assert ev2.emergency and sup.active == "K0" and "no earlier controller" in ev2.reason
    assert [e.kind for e in sup.events] == ["deployed", "withheld", "reverted", "reverted"]


def test_order_change_after_enrichment_is_supported() -> None:
    d = switch_dwell(0.8 * np.eye(3), 0.85 * np.eye(5))
    assert d.mu == pytest.approx((1 - 0.64) / (1 - 0.85**2)) and d.steps >= 1


def _lightly_damped_loops(rng: np.random.Generator, radii: list[np.ndarray], cond: float) -> list[np.ndarray]:
    """Block-diagonals of 2×2 rotations of the given radii under one similarity of condition
    ``cond``: discretized lightly damped structural loops (a design and its redesign) seen in
    non-modal coordinates."""
    n = 2 * radii[0].size
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = U @ np.diag(np.geomspace(1.0, cond, n)) @ V.T
    w = rng.uniform(0.05, 0.6, radii[0].size)
    loops = []
    for j, rs in enumerate(radii):
        D = np.zeros((n, n))
        for i, (r, wi) in enumerate(zip(rs, w * (1.0 + 0.05 * j))):
            D[2 * i:2 * i + 2, 2 * i:2 * i + 2] = r * np.array([[np.cos(wi), -np.sin(wi)], [np.sin(wi), np.cos(wi)]])
        loops.append(T @ D @ np.linalg.inv(T))
    return loops


def test_the_tight_certificate_releases_a_withheld_switch_earlier_and_the_switched_loop_stays_stable() -> None:
    """Under the AᵀPA − P = −I certificate the redesign waits thousands of steps; the SDP's
    certificate lets it in far sooner, never later, with μ no larger; switching back and forth
    at exactly the tight dwell is stable in simulation (Theorem 1)."""
    pytest.importorskip("cvxpy")
    rng = np.random.default_rng(4)
    A0, A1 = _lightly_damped_loops(rng, [np.array([0.995, 0.99, 0.98]), np.array([0.993, 0.992, 0.985])], 1e2)
    earliest = {}
    for certificate in ("lyapunov", "tight"):
        sup = SwitchSupervisor("old", A0, certificate=certificate, time_limit=5.0)
        event = sup.propose(10, "new", A1, label="redesign")
        earliest[certificate] = (event.kind, event.earliest_step, event.dwell)
    (kind, late, today), (_, soon, tight) = earliest["lyapunov"], earliest["tight"]
    assert kind == "withheld" and today.certificate == "lyapunov" and today.steps > 1000
    assert tight.certificate in ("sdp", "common_lyapunov") and tight.baseline_steps == today.steps
    assert soon < late / 10 and tight.mu <= today.mu
    # the switched system, held in each loop for the tight dwell: x decays
    x = rng.standard_normal(A0.shape[0])
    x0, k, j = np.linalg.norm(x), 0, 0
    while k < 4000:
        A = A0 if j % 2 == 0 else A1
        for _ in range(tight.steps):
            x = A @ x
        k, j = k + tight.steps, j + 1
    assert np.linalg.norm(x) < 1e-3 * x0


#: Two stable loops whose product is unstable (ρ(A₀A₁) ≈ 4.5): switching at every step diverges,
#: so no quadratic Lyapunov function is common to them.
NO_COMMON = (np.array([[0.5, 2.0], [0.0, 0.5]]), np.array([[0.5, 0.0], [2.0, 0.5]]))


def test_a_shared_lyapunov_function_is_found_for_nearby_loops_and_not_where_none_exists() -> None:
    from aurora_flow.algorithms.dwell_sdp import shared_lyapunov, verify_certificate

    A0 = np.array([[0.95, 0.3], [0.0, 0.9]])
    A1 = A0 + np.array([[0.0, 0.02], [0.01, -0.01]])
    P, rate = shared_lyapunov(A0, A1)
    assert rate < 1.0 and min(verify_certificate(A0, A1, P, P, rate, 1.0)) >= -1e-9
    assert max(abs(np.linalg.eigvals(NO_COMMON[0] @ NO_COMMON[1]))) > 1.0
    assert shared_lyapunov(*NO_COMMON) is None
    d = switch_dwell(A0, A1, certificate="tight")
    assert d.certificate == "common_lyapunov" and d.mu == 1.0 and d.steps == 1 and d.baseline_mu > 1.0


def test_an_order_above_max_order_keeps_the_lyapunov_certificate_and_says_why() -> None:
    d = switch_dwell(*NO_COMMON, certificate="tight", max_order=1)
    assert d.certificate == "lyapunov_fallback" and "max_order" in d.reason and d.steps == d.baseline_steps


def test_rule_none_records_the_dwell_and_deploys_at_once() -> None:
    """The classical baselines' switching: τ_d computed and recorded, no switch withheld."""
    A0, A1 = 0.9 * np.eye(2), np.array([[0.95, 0.3], [0.0, 0.5]])
    sup = SwitchSupervisor("K0", A0, step=100, rule="none")
    ev = sup.propose(103, "K1", A1)
    assert ev.kind == "deployed" and sup.active == "K1" and sup.last_switch_step == 103
    assert ev.reason == "dwell not enforced (τ_d recorded)"
    assert ev.dwell is not None and ev.dwell.steps == switch_dwell(A0, A1).steps > 3
    assert SwitchSupervisor("K0", A0, step=100).propose(103, "K1", A1).kind == "withheld"


@pytest.mark.parametrize(("mode", "dwell", "rule"), [("aurora", "auto", "paper"), ("rls", "auto", "none"),
                                                     ("gain_scheduled", "auto", "none"), ("rls", "paper", "paper"),
                                                     ("aurora", "lyapunov", "lyapunov")])
def test_theorem_1_dwell_is_auroras_and_the_baselines_deploy_at_once_unless_told(mode, dwell, rule):
    from aurora_flow.spec import SupervisionSpec
    from aurora_flow.supervision.runtime import dwell_rule

    assert dwell_rule(SupervisionSpec(mode=mode, dwell=dwell)) == rule
