# Nonlinear ROM of TIAGo (planar base + flexible torso and arm, N = 50, m = 8, p = 14), Data and
# ROM stages end to end (docs/robots.md, "Nonlinear ROMs on the robots").
#   aurora run pipelines/tiago.yaml --out out/
# Open-loop unstable about its trim (λ = 2.3, 1.5, 0.22 s⁻¹; the base and joint 1 are free), so
# the experiments run under a PD stabilizer on the torso and arm joints (data.stabilizer, 1.5 Hz,
# ζ = 1) tracking random smooth references of 0.05 rad / 0.05 m faded in from the trim (at
# 0.2 rad the light wrist joints swing to 1.4 rad); the ROM is validated in the same loop. The
# base stays free (stabilizer_radius 1: its integrators). Ts = 0.2 ms keeps the sampling_factor
# check (f_max = 210 Hz) at its default. spectral_radius linearizes the ROM open loop and cannot
# pass for a faithful ROM of an unstable plant (full model: ρ = 1.00046 at 0.2 ms).
name: tiago-rom
description: POD-Galerkin ROM of the full nonlinear rhs of TIAGo (kinetic test basis), validated on 15 unseen runs.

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

# Required by the schema; control is the next issue's job: lqr designs on a LinearROM and rejects
# this nonlinear ROM, so the control node fails and the evaluation is skipped.
control:
  plugin: lqr
  params: {}

evaluation:
  duration: 0.2
  plot: false
  scenarios:
    - {name: nominal}
