"""``lqr`` controller: harmonic (sinusoidal-reference) feedforward, Bryson input weight and the
output-feedback compensator used by the full-order check."""

from __future__ import annotations

import math

import numpy as np

from aurora_flow.algorithms.closed_loop import run_closed_loop
from aurora_flow.algorithms.simulation import make_stepper
from aurora_flow.contracts import LinearSystem
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams, harmonic_feedforward, input_weight


def _setup():
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    # the ROM itself as the plant: an exact model, so exact feedforward means zero steady error
    plant = LinearSystem(A=rom.Ar, B=rom.Br, C=rom.Cr, metadata=system.metadata)
    return system, data, rom, plant


def _sine_error(params: LQRParams, period: float, plant_scale: float = 1.0) -> float:
    system, data, rom, plant = _setup()
    plant = LinearSystem(A=plant_scale * plant.A, B=plant.B, C=plant.C, metadata=system.metadata)
    c = LQR().design(rom, data, system.metadata, params)
    Ts = rom.sample_time
    t = np.arange(1500) * Ts
    Y_ref = 0.3 * np.sin(2 * math.pi * t / period)[:, None] * np.ones((1, system.p))
    res = run_closed_loop(make_stepper(plant.A, plant.B, Ts), plant.C, c.policy(), Y_ref)
    tail = slice(1000, None)
    return float(np.linalg.norm(res.Y[tail] - Y_ref[tail]) / np.linalg.norm(Y_ref[tail]))


def test_harmonic_maps_solve_the_regulator_equations():
    _, _, rom, _ = _setup()
    w = 2.0
    X, U = harmonic_feedforward(rom.Ad, rom.Bd, rom.Cr, rom.Dr, w, rom.sample_time)
    z = np.exp(1j * w * rom.sample_time)
    np.testing.assert_allclose(rom.Ad @ X + rom.Bd @ U, z * X, atol=1e-10)
    np.testing.assert_allclose(rom.Cr @ X + rom.Dr @ U, np.eye(rom.Cr.shape[0]), atol=1e-10)


def test_sine_reference_tracked_exactly_with_harmonic_feedforward():
    period = 4.0  # tiny_system: τ_dom ≈ 1 s, Ts = 0.02 s
    base = dict(rho=1.0, integral=False, estimator="kalman")
    with_ff = _sine_error(LQRParams(**base, reference_period=period), period)
    without = _sine_error(LQRParams(**base), period)
    assert with_ff < 1e-6
    assert without > 1e-2  # the zero-frequency maps lag a sine


def test_input_weight_bryson():
    system = tiny_system()
    R = input_weight(system.metadata, system.m, "limits")
    hi = np.array([h for _, h in system.metadata.input_limits])
    np.testing.assert_allclose(np.diag(R), 1.0 / hi**2)
    np.testing.assert_array_equal(input_weight(system.metadata, system.m, "identity"), np.eye(system.m))


def test_compensator_closes_the_same_loop_as_loop_state_space():
    system, data, rom, _ = _setup()
    for integral, resonator in ((False, False), (True, False), (False, True), (True, True)):
        c = LQR().design(rom, data, system.metadata,
                         LQRParams(integral=integral, resonator=resonator, reference_period=4.0))
        AK, BK, CK, DK = c.compensator_state_space()
        A, B, C = rom.Ad, rom.Bd, rom.Cr
        Acl = np.block([[A + B @ DK @ C, B @ CK], [BK @ C, AK]])
        # separation principle: eig = eig(A − B K) ∪ eig(estimator error) ∪ …; compare with the
        # loop of loop_state_space closed by unit negative feedback
        AL, BL, CL, _ = c.loop_state_space()
        ref = np.sort_complex(np.linalg.eigvals(AL - BL @ CL))
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Acl)), ref, atol=1e-8)


def test_resonator_removes_sine_error_under_model_error():
    period = 4.0
    base = dict(rho=1.0, integral=False, estimator="kalman", reference_period=period)
    ff_only = _sine_error(LQRParams(**base), period, plant_scale=1.3)
    with_res = _sine_error(LQRParams(**base, resonator=True), period, plant_scale=1.3)
    assert ff_only > 1e-2  # the harmonic feedforward alone relies on the exact model
    assert with_res < 1e-3 * ff_only


def test_dc_gain_directions_match_the_summed_impulse_response():
    from aurora_flow.algorithms.lqr import dc_gain_directions

    _, _, rom, _ = _setup()
    # independent reference: G(1) = Σ_k C A^k B + D (the discrete step response's limit)
    G, Ak = rom.Dr.astype(float).copy(), np.eye(rom.order)
    for _ in range(20000):
        G += rom.Cr @ Ak @ rom.Bd
        Ak = Ak @ rom.Ad
    s_ref = np.linalg.svd(G, compute_uv=False)
    U, s = dc_gain_directions(rom.Ad, rom.Bd, rom.Cr, rom.Dr, 1e-9)
    np.testing.assert_allclose(s, s_ref, rtol=1e-6)
    np.testing.assert_allclose(U.T @ U, np.eye(U.shape[1]), atol=1e-12)
    cut = 0.5 * (s[0] + s[1]) / s[0]
    U1, _ = dc_gain_directions(rom.Ad, rom.Bd, rom.Cr, rom.Dr, cut)
    assert U1.shape == (rom.Cr.shape[0], 1)
    np.testing.assert_allclose(np.abs(U1[:, 0] @ np.linalg.svd(G)[0][:, 0]), 1.0, atol=1e-8)


def test_integral_rcond_drops_a_wrong_sign_weak_direction():
    import dataclasses

    system, data, rom, _ = _setup()
    # true plant: output 2 weak (gain × 0.01); the model has that weak output with the wrong sign
    C_true = np.diag([1.0, 0.01]) @ rom.Cr
    model = dataclasses.replace(rom, Cr=np.diag([1.0, -0.01]) @ rom.Cr)

    def true_radius(c):  # oracle state feedback on the true plant, integrator on the true error
        Acl = np.block([[rom.Ad - rom.Bd @ c.Kx, -rom.Bd @ c.Kz], [-c.Bw @ C_true, c.Aw]])
        return float(np.max(np.abs(np.linalg.eigvals(Acl))))

    base = dict(integral=True, estimator="projection")
    full = LQR().design(model, data, system.metadata, LQRParams(**base))
    every = LQR().design(model, data, system.metadata, LQRParams(**base, integral_rcond=1e-9))
    strong = LQR().design(model, data, system.metadata, LQRParams(**base, integral_rcond=0.1))
    assert true_radius(full) > 1.0  # integral action in the wrong-sign direction diverges
    assert strong.nz == 1 and true_radius(strong) < 1.0
    # keeping every direction is the full integrator in rotated coordinates: same loop
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(every.closed_loop_matrix()))),
                               np.sort(np.abs(np.linalg.eigvals(full.closed_loop_matrix()))), atol=1e-9)
    assert strong.summary()["integral_directions"] == 1


def test_estimator_and_integrator_follow_the_applied_input_under_an_outer_limit():
    """Actuator authority cut below the design's limits: with the applied-input feedback the Kalman
    prior predicts with the input the plant received and the integrator does not wind up."""
    system, data, rom, plant = _setup()
    c = LQR().design(rom, data, system.metadata, LQRParams(rho=1.0, integral=True, estimator="kalman"))
    Ts = rom.sample_time
    hi = np.array([h for _, h in system.metadata.input_limits])
    Y_ref = np.ones((600, system.p)) * 2.0  # beyond what 0.3 × the authority can reach
    seen = []

    class Spy:
        def __init__(self, policy):
            self.policy = policy

        def __getattr__(self, name):
            return getattr(self.policy, name)

        def step(self, y, y_ref, x=None, *, t=0.0):
            self.z_before = self.policy.z.copy()
            return self.policy.step(y, y_ref, x, t=t)

        def applied(self, u):
            self.policy.applied(u)
            seen.append((u.copy(), self.policy.prior.copy(), self.policy.r_hat.copy(), self.z_before,
                         self.policy.z.copy()))

    spy = Spy(c.policy())
    res = run_closed_loop(make_stepper(plant.A, plant.B, Ts), plant.C, spy, Y_ref, u_min=-0.3 * hi, u_max=0.3 * hi)
    assert res.stable and len(seen) > 10
    assert np.all(np.abs(res.U) <= 0.3 * hi + 1e-12)
    for u, prior, r_hat, z_before, z_after in seen:
        np.testing.assert_allclose(prior, c.Ad @ r_hat + c.Bd @ u, atol=1e-12)  # predicts with the applied u
        np.testing.assert_array_equal(z_after, z_before)  # conditional integration: no wind-up


def test_output_state_weight_is_the_documented_riccati_weight():
    """state_weight: output — K is the DARE gain for Q_r = C_rᵀ diag(1/Var y) C_r + floor·ΦᵀQ_xΦ,
    checked against scipy's dense DARE with the weight built here from the data."""
    import scipy.linalg as sla

    from aurora_flow.algorithms.lqr import state_weight_from_snapshots

    system, data, rom, _ = _setup()
    floor = 1e-2
    c = LQR().design(rom, data, system.metadata, LQRParams(rho=0.5, integral=False, estimator="projection",
                                                           state_weight="output", state_weight_floor=floor))
    Y = data.train.Y
    Q = rom.Cr.T @ np.diag(1.0 / Y.var(axis=0)) @ rom.Cr + floor * state_weight_from_snapshots(data.train.X, rom.basis)
    R = 0.5 * np.eye(system.m)
    P = sla.solve_discrete_are(rom.Ad, rom.Bd, Q, R)
    K = np.linalg.solve(R + rom.Bd.T @ P @ rom.Bd, rom.Bd.T @ P @ rom.Ad)
    np.testing.assert_allclose(c.K, K, rtol=1e-7, atol=1e-10)
    # and it is a different design from the paper's variance weight (the default)
    v = LQR().design(rom, data, system.metadata, LQRParams(rho=0.5, integral=False, estimator="projection"))
    assert np.linalg.norm(v.K - c.K) > 1e-3 * np.linalg.norm(v.K)


def test_output_state_weight_minimises_the_output_cost():
    """floor 0: the gain minimises Σ yᵀ diag(1/Var y) y + uᵀRu from any initial state (LQR
    optimality, the cost is x0ᵀ P x0), so the paper's variance-weight gain does no better on it;
    and the loop is stable without the floor (the tiny ROM is stable)."""
    system, data, rom, _ = _setup()
    W = np.diag(1.0 / data.train.Y.var(axis=0))
    R = 10.0 * np.eye(system.m)
    rng = np.random.default_rng(0)

    def output_cost(K, x0):
        Acl, x, e = rom.Ad - rom.Bd @ K, x0.copy(), 0.0
        for _ in range(20000):
            y, u = rom.Cr @ x, -K @ x
            e += float(y @ W @ y + u @ R @ u)
            x = Acl @ x
        return e

    base = dict(rho=10.0, integral=False, estimator="projection")
    var = LQR().design(rom, data, system.metadata, LQRParams(**base))
    out = LQR().design(rom, data, system.metadata, LQRParams(**base, state_weight="output", state_weight_floor=0.0))
    assert np.max(np.abs(np.linalg.eigvals(out.closed_loop_matrix()))) < 1.0
    for _ in range(3):
        x0 = rng.standard_normal(rom.order)
        cost = output_cost(out.K, x0)
        np.testing.assert_allclose(cost, x0 @ out.P @ x0, rtol=1e-6)
        assert cost < output_cost(var.K, x0)


def test_default_integral_action_acts_only_where_the_inputs_reach():
    """p > m: integrating every output is unstabilizable (no LQR gain exists); the default
    integrates the DC gain's range (rank m), and the loop holds a reachable constant reference."""
    from dataclasses import replace

    system, data, rom, plant = _setup()
    m = rom.Bd.shape[1]
    C = np.vstack([plant.C, plant.C[:1] + plant.C[-1:]])  # a third output, the sum of the two
    widen = lambda tr: replace(tr, Y=np.hstack([tr.Y, tr.Y[:, :1] + tr.Y[:, -1:]]))  # noqa: E731
    data_wide = replace(data, train=widen(data.train), validation=widen(data.validation))
    rom_wide = replace(rom, Cr=C, Dr=np.zeros((C.shape[0], m)))
    controller = LQR().design(rom_wide, data_wide, system.metadata, LQRParams())
    assert controller.summary()["integral_directions"] == m
    assert LQR().design(rom, data, system.metadata, LQRParams()).integral_directions is None  # square: as before

    G = C @ np.linalg.solve(np.eye(rom.order) - rom.Ad, rom.Bd)  # DC gain: y_ref = G u is reachable
    y_ref = G @ np.full(m, 0.2)
    Ts = rom.sample_time
    res = run_closed_loop(make_stepper(0.9 * plant.A, plant.B, Ts), C, controller.policy(),
                          np.tile(y_ref, (3000, 1)))
    assert np.linalg.norm(res.Y[-1] - y_ref) < 1e-3 * np.linalg.norm(y_ref)  # integral action under a model error


def test_runtime_policy_runs_the_verified_compensator():
    """The policy's recursion (filter r̂_k = r̂⁻_k + M(y_k − C r̂⁻_k), u_k = −K_x r̂_k − K_z z_k,
    r̂⁻_{k+1} = A_d r̂_k + B_d u_k, z_{k+1} = A_w z_k − B_w y_k) is the compensator
    (A_K, B_K, C_K, D_K) the control stage verifies on the full-order model: on the same
    measurements (y_ref = 0, inside the limits) both give the same inputs. Feeding back the
    prior r̂⁻ instead of the filtered r̂ would deploy a loop that was never verified."""
    system, data, rom, _ = _setup()
    rng = np.random.default_rng(3)
    for integral in (False, True):
        c = LQR().design(rom, data, system.metadata, LQRParams(integral=integral, estimator="kalman"))
        AK, BK, CK, DK = c.compensator_state_space()
        Y = 1e-3 * rng.standard_normal((200, system.p))
        policy, xi = c.policy(), np.zeros(AK.shape[0])
        policy.reset(Y[0])
        zero = np.zeros(system.p)
        for y in Y:
            u = policy.step(y, zero)
            u_ref = CK @ xi + DK @ y
            xi = AK @ xi + BK @ y
            np.testing.assert_allclose(u, u_ref, rtol=1e-9, atol=1e-15)
        assert np.max(np.abs(u_ref)) > 1e-6  # the inputs are not trivially zero


def test_on_a_nonlinear_rom_lqr_designs_on_its_linearization_and_tracks_the_nonlinear_plant():
    """A nonlinear ROM is linearized at the experiments' starting point; the law runs in output
    deviations from that point, and with integral action the nonlinear plant tracks a step."""
    import copy

    from aurora_flow.testing import _tiny_semilinear
    from aurora_flow_plugins.rom_methods.nonlinear_pod import NonlinearPOD, NonlinearPODParams

    system, data = _tiny_semilinear()
    rom = NonlinearPOD().reduce(system, data, NonlinearPODParams(order=8), data.sample_time)
    c = LQR().design(rom, data, system.metadata, LQRParams(integral=True))
    assert c.operating_point is not None and c.summary()["linearized"]
    np.testing.assert_allclose(c.Ad, rom.linearize(rom.project(data.train.X[:, 0]), np.zeros(system.m)).Ad)
    assert max(abs(np.linalg.eigvals(c.closed_loop_matrix()))) < 1.0
    Ts = data.sample_time
    Y_ref = np.full((1500, system.p), 0.5)
    res = run_closed_loop(system.stepper(Ts), system.C, c.policy(), Y_ref)
    assert np.all(np.isfinite(res.Y)) and np.max(np.abs(res.Y[-100:] - 0.5)) < 1e-3

    # the same law seen through an output offset: measurements and references shifted alike
    shifted = copy.copy(c)
    y_op = np.linspace(1.0, 2.0, system.p)
    shifted.operating_point = (c.operating_point[0], c.operating_point[1] + y_op)
    plain, moved = c.policy(), shifted.policy()
    rng = np.random.default_rng(3)
    for _ in range(5):
        y, y_ref = rng.standard_normal(system.p), rng.standard_normal(system.p)
        np.testing.assert_allclose(moved.step(y + y_op, y_ref + y_op), plain.step(y, y_ref), atol=1e-12)


def test_on_a_nonlinear_rom_the_projection_estimator_is_refused():
    import pytest

    from aurora_flow.testing import _tiny_semilinear
    from aurora_flow_plugins.rom_methods.nonlinear_pod import NonlinearPOD, NonlinearPODParams

    system, data = _tiny_semilinear()
    rom = NonlinearPOD().reduce(system, data, NonlinearPODParams(order=8), data.sample_time)
    with pytest.raises(ValueError, match="needs estimator: kalman"):
        LQR().design(rom, data, system.metadata, LQRParams(estimator="projection"))


def test_alignment_leaves_the_harmonic_feedforward_memory_and_reads_the_oracle_state():
    """``align`` evaluates the law once without advancing it: the sine feedforward's memory of
    the last reference sample stays as it was (the next step's phasor is the same as without the
    alignment), and a projection-estimator design reads r̂ = Ψᵀx from the state it is given."""
    system, data, rom, _ = _setup()
    period = 4.0
    for estimator in ("kalman", "projection"):
        design = LQR().design(rom, data, system.metadata,
                              LQRParams(rho=1.0, integral=True, estimator=estimator, reference_period=period))
        x = np.linspace(-0.01, 0.01, system.n) if estimator == "projection" else None
        y = np.full(system.p, 0.01)
        aligned, plain = design.policy(), design.policy()
        Ts = design.sample_time
        for k in range(3):  # a few samples of the sine, so the memory holds a nonzero sample
            y_ref = np.full(system.p, 0.3 * math.sin(2 * math.pi * k * Ts / period))
            aligned.step(y, y_ref, x)
            plain.step(y, y_ref, x)
        memory = aligned.ref_prev.copy()
        y_next = np.full(system.p, 0.3 * math.sin(2 * math.pi * 3 * Ts / period))
        u_before = aligned._law(y, y_next, x, remember=False)[3]
        aligned.align(u_before + 0.05, y, y_next, x)
        np.testing.assert_array_equal(aligned.ref_prev, memory)
        # the alignment moved only z, by exactly what makes the next input the target
        np.testing.assert_allclose(aligned.step(y, y_next, x), u_before + 0.05, atol=1e-10)
        plain.step(y, y_next, x)
        np.testing.assert_array_equal(aligned.ref_prev, plain.ref_prev)


def test_reset_from_a_known_state_starts_the_estimate_in_deviations_from_the_operating_point():
    """On a linearized design the estimate lives in deviations from the operating point: a reset
    from the known initial state x₀ starts the prior at Ψᵀ(x₀ − x_op), so x₀ = x_op starts it at 0;
    without x₀ it starts at 0 whatever the design."""
    import copy

    from aurora_flow.testing import _tiny_semilinear
    from aurora_flow_plugins.rom_methods.nonlinear_pod import NonlinearPOD, NonlinearPODParams

    system, data = _tiny_semilinear()
    rom = NonlinearPOD().reduce(system, data, NonlinearPODParams(order=8), data.sample_time)
    c = copy.copy(LQR().design(rom, data, system.metadata, LQRParams(integral=True)))
    x_op = np.linspace(0.1, 0.4, system.n)  # an operating point away from the origin
    c.operating_point = (x_op, system.C @ x_op)
    delta = np.linspace(-0.02, 0.03, system.n)
    policy = c.policy()
    y0 = system.C @ x_op
    policy.reset(y0, x_op)
    np.testing.assert_allclose(policy.prior, 0.0, atol=1e-14)
    policy.reset(y0, x_op + delta)
    np.testing.assert_allclose(policy.prior, c.left_basis.T @ delta, rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(policy.prior) > 1e-3
    np.testing.assert_array_equal(policy.r_hat, policy.prior)
    policy.reset(y0)
    np.testing.assert_array_equal(policy.prior, np.zeros(c.Ad.shape[0]))
