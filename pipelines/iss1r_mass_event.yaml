# The paper's C2 event on ISS 1R ("online monitoring during a C2 event: a +20 % mass change"),
# on AURORA's ISS 1R design (pipelines/iss1r.yaml, same data, ROM and controller).
# The paper's change arrives at 15 s. Here a monitoring window spans one closed-loop time
# constant (27 s) and τ is calibrated on 20 healthy windows, so the monitor watches from about
# 230 s on; the mass changes at 250 s (docs/readings.md §16). Four scenarios: +20 % as a step and
# as a 50 s ramp, and ×2, ×3 as steps, to show where the change crosses τ.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/iss1r_mass_event.yaml --out out/iss1r-event
#   AURORA_DATA_DIR=/path/to/benchmarks aurora compare pipelines/iss1r_mass_event.yaml
name: iss1r-mass-event
description: ISS 1R under a mid-run mass change, supervised by AURORA (the paper's C2 event figure).

system:
  plugin: iss1r

data:
  excitation: {plugin: prbs, params: {band: 0.1}}
  amplitude: 0.5
  duration: 100.0

rom:                               # modal truncation (whole modal pairs by H∞ contribution) keeps the low-
  plugin: modal_truncation         # frequency modes the 50 s sine excites: r = 32, J_track 3.5 % against 4.3 %
  params: {rel_tol: 0.01}          # with BT r = 52, healthy ROM residual ρ̄_w ≈ 0.03 (BT: 0.08, inside [ρ_lo, ρ_hi])

control:
  plugin: lqr                      # ρ = 1e3 in limit units: robust to ±20 % mass (full-order check)
  params: {rho: 1000.0, input_weighting: limits, integral: false, estimator: kalman,
           measurement_noise: 0.3, reference_period: 50.0}

evaluation:
  duration: 500.0
  reference: {kind: sine, amplitude: 1.0, start: 0.0, period: 50.0, ramp: 50.0}
  noise_std: 0.01
  scenarios:
    - {name: mass+20pct-step, seed: 0, perturbation: {mass: 1.2, at: 250.0}}
    - {name: mass+20pct-ramp, seed: 0, perturbation: {mass: 1.2, at: 250.0, ramp: 50.0}}
    - {name: mass-x2-step, seed: 0, perturbation: {mass: 2.0, at: 250.0}}
    - {name: mass-x3-step, seed: 0, perturbation: {mass: 3.0, at: 250.0}}

supervision:
  mode: aurora
  monitor_start: 100.0          # seconds: the reference has faded in (50 s) and the loop settled
