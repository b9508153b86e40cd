# A mid-run change on the flexible Panda, supervised by AURORA: the robot's counterpart of the
# ISS 1R C2 event, on AURORA's Panda design (pipelines/panda.yaml: same data, ROM and controller).
# τ is calibrated on 20 healthy windows (7.2 s), so the change arrives at 8 s of a 14 s run; the
# first trajectory of panda.yaml (0.2 rad at 0.5 Hz). Damping × 1.2 is what the integrator cannot
# absorb on a moving reference (docs/robots.md), mass × 1.2 is what it can.
#   aurora run pipelines/panda_damping_event.yaml --out out/panda-event
#   aurora compare pipelines/panda_damping_event.yaml --modes none,rls,aurora
name: panda-damping-event
description: The flexible Panda under a mid-run joint-damping or mass change, supervised by AURORA.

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
  duration: 14.0                            # s; 70 000 steps at 5 kHz per scenario
  plot: true
  reference: {kind: sine, amplitude: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0, 0, 0, 0, 0, 0, 0], period: 2.0, start: 0.2, ramp: 0.5}
  scenarios:
    - {name: damping+20pct-at-8s, perturbation: {damping: 1.2, at: 8.0}}
    - {name: mass+20pct-at-8s, perturbation: {mass: 1.2, at: 8.0}}

supervision:
  mode: aurora
