# Flexible-link Franka Panda (N = 42, m = 7, p = 14): joint-space trajectory tracking.
# Expert baseline (paper "Expert Baselines": structure-preserving reduction with computed
# torque): the Lagrangian Galerkin ROM with 4 bending modes and computed torque on its rigid
# robot, error dynamics at 2 Hz, ζ = 1 (the first clamped bending mode is 7.1 Hz).
# 8 scenarios: 4 nominal joint trajectories and ±20 % mass, damping on the first.
#   aurora run pipelines/expert/panda.yaml --out out/expert-panda
name: expert-panda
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
  params: {bandwidth_hz: 2.0, damping_ratio: 1.0}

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
