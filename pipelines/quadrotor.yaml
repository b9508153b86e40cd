# Iris quadrotor with a payload on an elastic cord (N = 288, m = 4, p = 6): position and yaw
# tracking. An EDMDc (Koopman with control) ROM and real-time nonlinear MPC on it (the paper's
# "DMD-Koopman with nonlinear MPC"; docs/robots.md, "Control: the quadrotor"), evaluated on the
# full model: 4 flight paths and ±20 % payload mass and rotor thrust constant on the first.
#   aurora run pipelines/quadrotor.yaml --out out/quadrotor
# Hover is not asymptotically stable open loop (position, yaw: integrators; attitude: double
# integrators; λ = 0.0044 s⁻¹), so the experiments are short (2 s) open-loop rotor multisines
# faded in from hover: excursions ≤ 0.4 m and 0.06 rad. spectral_radius cannot pass for a faithful
# ROM (the full model's ρ ≥ 1).
name: quadrotor
description: Position and yaw tracking of a quadrotor carrying a cord-suspended payload; EDMDc ROM + real-time NMPC on it.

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

# Nonlinear MPC on the EDMDc predictor itself (the paper's "DMD-Koopman with nonlinear MPC"): the
# re-lifted step is a CasADi graph, one Gauss–Newton step per 5 ms sample (RTI, DAQP), horizon 20,
# the rotor range as hard bounds, a constant input disturbance estimated (position and yaw are
# integrators: an output disturbance is not detectable), outputs weighted uniformly (output_weight:
# uniform; Bryson's 1/var y_train weighs yaw, excited to 0.06 rad, so far above position that on
# the descent-and-turn path two rotors saturate turning and y runs away: J 40-135 %).
# The checks that need every loop mode to decay cannot pass: the cord's transverse modes have no
# damping in the model (axial damping only) and no rotor command reaches two of them (15 Hz).
control:
  plugin: nonlinear_mpc
  params: {horizon: 20, disturbance: input, symbolic: SX, output_weight: uniform}

evaluation:
  duration: 6.0
  # outputs x, y, z [m], rotation vector φx, φy, φz [rad]; a raised-cosine move over 1.5 s
  reference: {kind: step, amplitude: [0.3, 0.2, 0.3, 0.0, 0.0, 0.2], start: 0.5, ramp: 1.5}
  scenarios:
    - {name: nominal}                        # diagonal climb with a yaw turn
    - {name: nominal-climb, reference: {kind: step, amplitude: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0], start: 0.5, ramp: 1.5}}
    - {name: nominal-lateral, reference: {kind: step, amplitude: [-0.4, 0.0, 0.0, 0.0, 0.0, 0.0], start: 0.5, ramp: 1.5}}
    - {name: nominal-descent-turn, reference: {kind: step, amplitude: [0.0, -0.3, -0.2, 0.0, 0.0, -0.3], start: 0.5, ramp: 1.5}}
    - {name: payload+20pct, perturbation: {payload_mass: 1.2}}
    - {name: payload-20pct, perturbation: {payload_mass: 0.8}}
    - {name: thrust+20pct, perturbation: {rotor_thrust: 1.2}}
    - {name: thrust-20pct, perturbation: {rotor_thrust: 0.8}}

# Supervision (`aurora compare`, mode rls / aurora): windows of 50 samples of 4 control steps,
# 1 s. The automatic stride makes a window span one closed-loop time constant, here the 15 s of
# the payload's barely damped swing on the cord, and a 6 s scenario would close no window.
supervision: {stride: 4}
