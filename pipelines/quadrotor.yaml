# EDMDc (Koopman with control) ROM of the Iris quadrotor with a payload on an elastic cord
# (N = 288, m = 4, p = 6), Data and ROM stages end to end (docs/robots.md, "Nonlinear ROMs on
# the robots").
#   aurora run pipelines/quadrotor.yaml --out out/
# Hover is not asymptotically stable open loop (position, yaw: integrators; attitude: double
# integrators; λ = 0.0044 s⁻¹), so the experiments are short (2 s) open-loop rotor multisines
# faded in from hover: excursions ≤ 0.4 m and 0.06 rad. spectral_radius cannot pass for a faithful
# ROM (the full model's ρ ≥ 1).
name: quadrotor-rom
description: EDMDc of the quadrotor with a cord-suspended payload, validated on 15 unseen runs.

system:
  plugin: quadrotor
  params: {}                                # Ts = 5 ms, SDIRK2

data:
  excitation:
    plugin: smooth_multisine
    params: {f_low: 0.5, f_high: 20.0, fade_in: 0.2}
  amplitude: 0.02                           # 2 % of the motor range around hover
  duration: 2.0
  validation_experiments: 15
  max_snapshots: 401                        # consecutive snapshots: EDMDc fits one-step pairs
  quality:
    # f_max in this check is 1/(2π τ_fast) = 5.7 kHz, the cord's axial mode (|λ| = 3.6e4 s⁻¹),
    # which the L-stable SDIRK2 integrates and no ROM represents; 20·f_max would need Ts = 9 µs.
    # The threshold records what Ts = 5 ms gives (f_s/f_max = 0.035): the excitation (≤ 20 Hz)
    # sits 5× below Nyquist, the vehicle and pendulum modes (≤ 10 Hz) 10×.
    sampling_factor_min: 0.03

rom:
  plugin: edmdc
  # rigid body exact + 4 mass-weighted POD modes of the cord relative to the body (r = 20),
  # observables: thrust direction R(φ)e_z − e_z and ω ωᵀ (29 in the dictionary), re-lifted each step;
  # fitted on the training run and 7 runs under sign-flipped, channel-permuted copies of its input
  params: {order: 4, training_runs: 7, permute_inputs: true}

# Required by the schema; control is the next issue's job: lqr designs on a LinearROM and rejects
# this nonlinear ROM, so the control node fails and the evaluation is skipped.
control:
  plugin: lqr
  params: {}

evaluation:
  duration: 0.5
  plot: false
  scenarios:
    - {name: nominal}
