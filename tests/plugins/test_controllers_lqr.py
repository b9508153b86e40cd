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
