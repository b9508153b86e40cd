# Flexible-link Franka Panda (N = 42, m = 7, p = 14): joint-space trajectory tracking.
# AURORA's design: structure-preserving (Lagrangian) Galerkin ROM, 7 rigid + 4 bending modes
# (r = 22), and computed torque on the ROM's rigid robot with integral action (the bending the
# rigid model leaves out and a wrong mass both leave a steady error under gravity; the integrator
# removes it). The expert baseline is pipelines/expert/panda.yaml (the same law without it).
# 8 scenarios: 4 nominal joint trajectories and ±20 % mass, damping on the first.
#   aurora run pipelines/panda.yaml --out out/panda
# The arm is open-loop unstable about its trim (gravity: λ = 4.3, 4.2, 1.4 s⁻¹; joint 1 is an
# integrator), so the experiments run under a joint PD stabilizer (data.stabilizer, 1.5 Hz,
# ζ = 1) tracking random smooth joint references of 0.15 rad faded in from the trim; the
# recorded U is what the plant received, and the ROM is validated in the same loop. Ts = 0.2 ms
# so that the Data stage's sampling_factor check (f_s ≥ 20·f_max, f_max = 170 Hz from τ_fast)
# holds at its default (the sampled PD loop is stable there: stabilizer_radius 0.99993).
# The ROM stage's spectral_radius check cannot pass: it linearizes the ROM open loop, and a
# faithful ROM of an unstable plant is unstable (the full model's own ρ at 0.2 ms is 1.00086).
name: panda
description: Joint-space trajectory tracking of the flexible Panda; Lagrangian ROM + computed torque (paper Table 1).

system:
  plugin: panda
  params: {sample_time: 0.0002}             # 5 kHz (RK4, one step per sample)

data:
  excitation:
    plugin: smooth_multisine                # joint references, below the 7.1 Hz first clamped bending mode
    params: {f_low: 0.25, f_high: 3.0, fade_in: 0.5}
  stabilizer: {bandwidth_hz: 1.5, damping_ratio: 1.0, reference_amplitude: 0.15}   # rad
  duration: 4.0
  validation_experiments: 15                # the nonlinear ROM is validated on 15 unseen runs
  max_snapshots: 20001                      # every sample kept

rom:
  plugin: second_order_galerkin
  params: {elastic_modes: 4, integrator: heun}   # 7 rigid + 4 clamped bending modes, r = 22
  # accepted on purpose: spectral_radius linearizes the ROM open loop, and a faithful ROM of
  # this unstable arm is unstable (the full model's own ρ at 0.2 ms is 1.00086)
  validation: {enforce: false}

control:
  plugin: computed_torque
  params: {bandwidth_hz: 2.0, integral: true}   # the first clamped bending mode is 7.1 Hz

evaluation:
  duration: 4.0                             # s; 20 000 steps at 5 kHz per scenario
  plot: true
  # Joint-space trajectories: excursions of every joint from the nominal pose (rad; the seven
  # rate outputs track the exact derivative, docs/readings.md §14), faded in over 0.5 s.
  reference: {kind: sine, amplitude: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0, 0, 0, 0, 0, 0, 0], period: 2.0, start: 0.2, ramp: 0.5}
  scenarios:
    - {name: nominal}                       # 0.2 rad at 0.5 Hz
    - {name: nominal-fast, reference: {kind: sine, amplitude: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0, 0, 0, 0, 0, 0, 0], period: 0.5, start: 0.2, ramp: 0.5}}
    - {name: nominal-point-to-point, reference: {kind: step, amplitude: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0, 0, 0, 0, 0, 0, 0], start: 0.2, ramp: 0.6}}
    - {name: nominal-mixed, reference: {kind: sine, amplitude: [0.2, -0.15, 0.2, -0.2, 0.3, -0.3, 0.3, 0, 0, 0, 0, 0, 0, 0], period: 1.0, start: 0.2, ramp: 0.5}}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
