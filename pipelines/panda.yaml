# Nonlinear ROM of the flexible-link Franka Panda (N = 42, m = 7, p = 14), Data and ROM stages
# end to end (docs/robots.md, "Nonlinear ROMs on the robots").
#   aurora run pipelines/panda.yaml --out out/
# The arm is open-loop unstable about its trim (gravity: λ = 4.3, 4.2, 1.4 s⁻¹; joint 1 is an
# integrator), so the experiments run under a joint PD stabilizer (data.stabilizer, 1.5 Hz,
# ζ = 1) tracking random smooth joint references of 0.15 rad faded in from the trim; the
# recorded U is what the plant received, and the ROM is validated in the same loop. Ts = 0.2 ms
# so that the Data stage's sampling_factor check (f_s ≥ 20·f_max, f_max = 170 Hz from τ_fast)
# holds at its default (the sampled PD loop is stable there: stabilizer_radius 0.99993).
# The ROM stage's spectral_radius check cannot pass: it linearizes the ROM open loop, and a
# faithful ROM of an unstable plant is unstable (the full model's own ρ at 0.2 ms is 1.00086).
name: panda-rom
description: Structure-preserving (Lagrangian) Galerkin ROM of the flexible Panda, validated on 15 unseen runs.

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

# A control section is required by the pipeline schema. Control on these ROMs is the next
# issue's job: lqr designs on a LinearROM (rom.Ad, rom.Bd) and rejects a nonlinear ROM, so this
# node fails and the evaluation is skipped; the Data and ROM checks are the subject here.
control:
  plugin: lqr
  params: {}

evaluation:
  duration: 0.2
  plot: false
  scenarios:
    - {name: nominal}
