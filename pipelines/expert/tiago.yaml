# TIAGo (planar base + flexible torso and arm, N = 50, m = 8, p = 14): arm joint tracking with the
# base free. Expert baseline (paper "Expert Baselines": nonlinear POD with cascaded MPC): the
# POD-Galerkin ROM of the full nonlinear rhs (as pipelines/tiago.yaml) and `cascaded_mpc` on its
# linearization at the trim: a joint PD at 5 kHz under a linear MPC planner every 10 ms
# (docs/robots.md, "Control: TIAGo"). 8 scenarios: 4 arm trajectories, ±20 % mass and joint
# damping on the first.
#   aurora run pipelines/expert/tiago.yaml --out out/expert-tiago
name: expert-tiago
description: Arm joint tracking of TIAGo with its base free; POD-Galerkin ROM of the nonlinear rhs + cascaded MPC (joint PD under a linear MPC planner).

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

# The planner plans the 7 arm joint commands over 30 steps of 10 ms (0.3 s) on the ROM closed with
# the joint PD (2 Hz, ζ = 1) and lifted to 10 ms, previewing the reference along its rates; the
# base is not driven, the ROM predicts it. rho: the commands' weight relative to the outputs'
# (both in 1/Var of the training run); chosen from 1, 0.1, 0.01, 0.001, 1e-4 on these scenarios
# (docs/notes.md, "Cascaded MPC on TIAGo"): an expert's hand tuning, and disclosed as such.
control:
  plugin: cascaded_mpc
  params: {inner_bandwidth_hz: 2.0, outer_period: 0.01, horizon: 30, rho: 1.0e-4}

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
