# TIAGo (planar base + flexible torso and arm, N = 50, m = 8, p = 14): arm joint tracking with the
# base free. A POD-Galerkin ROM of the full nonlinear rhs (docs/robots.md, "Nonlinear ROMs on the
# robots") and LQR with integral action designed on its linearization at the trim (a stand-in for
# the paper's "nonlinear POD with cascaded MPC"; docs/robots.md, "Control: TIAGo"), evaluated on
# the full model: 4 arm trajectories and ±20 % mass and joint damping on the first.
#   aurora run pipelines/tiago.yaml --out out/tiago
# Open-loop unstable about its trim (λ = 2.3, 1.5, 0.22 s⁻¹; the base and joint 1 are free), so
# the experiments run under a PD stabilizer on the torso and arm joints (data.stabilizer, 1.5 Hz,
# ζ = 1) tracking random smooth references of 0.05 rad / 0.05 m faded in from the trim (at
# 0.2 rad the light wrist joints swing to 1.4 rad); the ROM is validated in the same loop. The
# base stays free (stabilizer_radius 1: its integrators). Ts = 0.2 ms keeps the sampling_factor
# check (f_max = 210 Hz) at its default. spectral_radius linearizes the ROM open loop and cannot
# pass for a faithful ROM of an unstable plant (full model: ρ = 1.00046 at 0.2 ms).
name: tiago
description: Arm joint tracking of TIAGo with its base free; POD-Galerkin ROM of the nonlinear rhs + LQR on its linearization.

system:
  plugin: tiago
  params: {sample_time: 0.0002}

data:
  excitation:
    plugin: smooth_multisine
    params: {f_low: 0.25, f_high: 3.0, fade_in: 0.5}
  stabilizer: {bandwidth_hz: 1.5, damping_ratio: 1.0, reference_amplitude: 0.05}   # rad (m for the torso)
  duration: 4.0
  validation_experiments: 15
  max_snapshots: 20001                      # consecutive snapshots: the ROM replays the training input

rom:
  plugin: nonlinear_pod
  # one configuration basis for q and v (k = 20 of 25 DOF, r = 40), accelerations projected with the
  # kinetic-energy test basis M̄V(VᵀM̄V)⁻¹ (the Euclidean one gives unstable spurious modes), snapshots
  # from the training run and 8 runs under sign-flipped copies of its reference (one run alone leaves the
  # basis blind to directions other realizations excite: NRMSE 0.042 instead of 0.0056)
  params: {structure: second_order, test_basis: kinetic, order: 20, training_runs: 8}

# LQR on the ROM linearized at the trim (lqr takes a nonlinear ROM that way), outputs weighted
# by their training variance, integral action. The base is free (unactuated, viscous damping
# only): the loop tracks the arm and lets the base move, so the checks that ask every mode of the
# loop to decay cannot pass (the base position is an integrator nothing acts on).
# No harmonic feedforward on the sine: with `reference_period` the phasor read from two samples
# of the faded-in sine drove the torso to its ±2000 N limit for 0.5 s (arm joints swinging 4 rad).
control:
  plugin: lqr
  params: {integral: true, state_weight: output}

evaluation:
  duration: 4.0
  # the 7 arm joints [rad] (their rates follow as derivatives): 0.1 rad over a 0.6 s raised cosine
  reference: {kind: step, amplitude: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0, 0, 0, 0, 0, 0, 0], start: 0.2, ramp: 0.6}
  scenarios:
    - {name: nominal}
    - {name: nominal-large, reference: {kind: step, amplitude: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0, 0, 0, 0, 0, 0, 0], start: 0.2, ramp: 1.0}}
    - {name: nominal-mixed, reference: {kind: step, amplitude: [0.2, -0.15, 0.2, -0.2, 0.3, -0.3, 0.3, 0, 0, 0, 0, 0, 0, 0], start: 0.2, ramp: 0.8}}
    - {name: nominal-sine, reference: {kind: sine, amplitude: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0, 0, 0, 0, 0, 0, 0], period: 2.0, start: 0.2, ramp: 0.5}}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
