# Expert static baseline (paper "Expert Baselines"): structure-preserving reduction + LQR; the stand-in is modal truncation
# keeping whole dominant modal pairs (decoupled damped oscillators) by H∞ contribution. Supervision off;
# the GS / RLS-A columns use the same file with `supervision.mode: gain_scheduled | rls`.
# ISS 12A (SLICOT, N = 1412, m = p = 3): attitude(-rate) tracking. The outputs are angular
# rates (zero DC gain), so each follows a sine of period 50 s (below the first flexible mode)
# and the LQR uses the harmonic feedforward at that frequency (reference_period), no
# integrator. τ_dom = 485 s would make the default horizons (10 τ_dom of data, 12 τ_dom of
# evaluation) far too long at Ts = 10 ms — they are shortened here.
# 8 scenarios: 4 nominal (noise seeds 0-3, reference ±1 / ±0.5) and ±20 % mass, damping.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/expert/iss12a.yaml --out out/expert-iss12a
name: expert-iss12a
description: ISS 12A attitude-rate tracking with a modal-truncation ROM and LQR (paper Table 1).

system:
  plugin: iss12a

data:
  excitation: {plugin: prbs, params: {band: 0.05}}
  amplitude: 0.5
  duration: 40.0

rom:
  plugin: modal_truncation        # the 60 modal states (30 oscillators) of largest H∞ contribution
  params: {order: 60}

control:
  plugin: lqr                      # ρ = 1e3 in limit units: robust to ±20 % mass (full-order check)
  params: {rho: 1000.0, input_weighting: limits, integral: false, estimator: kalman,
           measurement_noise: 0.3, reference_period: 50.0}

evaluation:
  duration: 150.0
  reference: {kind: sine, amplitude: 1.0, start: 0.0, period: 50.0, ramp: 50.0}
  noise_std: 0.01
  scenarios:
    - {name: nominal-1, seed: 0}
    - {name: nominal-2, seed: 1, reference: {kind: sine, amplitude: -1.0, start: 0.0, period: 50.0, ramp: 50.0}}
    - {name: nominal-3, seed: 2, reference: {kind: sine, amplitude: 0.5, start: 0.0, period: 50.0, ramp: 50.0}}
    - {name: nominal-4, seed: 3, reference: {kind: sine, amplitude: -0.5, start: 0.0, period: 50.0, ramp: 50.0}}
    - {name: mass+20pct, seed: 4, perturbation: {mass: 1.2}}
    - {name: mass-20pct, seed: 5, perturbation: {mass: 0.8}}
    - {name: damping+20pct, seed: 6, perturbation: {damping: 1.2}}
    - {name: damping-20pct, seed: 7, perturbation: {damping: 0.8}}
