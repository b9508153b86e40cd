# AURORA's design (the expert baseline of the comparison tables is pipelines/expert/iss12a.yaml).
# ISS 12A (SLICOT, N = 1412, m = p = 3): attitude(-rate) tracking. The outputs are angular
# rates (zero DC gain), so each follows a sine of period 50 s (below the first flexible mode)
# and the LQR uses the harmonic feedforward at that frequency (reference_period), no
# integrator. τ_dom = 485 s would make the default horizons (10 τ_dom of data, 12 τ_dom of
# evaluation) far too long at Ts = 10 ms — they are shortened here.
# The reference fades in over one period (ramp: 50 s, raised cosine): a sine switched on at full
# slope excites lightly damped flexible modes (open-loop time constants up to the τ_dom above) that
# the low-gain LQR cannot damp, and their decay, not the tracking, then dominated J_track
# (the scoring window starts after the ramp, at 2 τ of the ROM closed loop).
# 8 scenarios: 4 nominal (noise seeds 0-3, reference ±1 / ±0.5) and ±20 % mass, damping.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/iss12a.yaml --out out/iss12a
name: iss12a
description: ISS 12A attitude-rate tracking with a modal-truncation ROM and LQR (paper Table 1).

system:
  plugin: iss12a

data:
  excitation: {plugin: prbs, params: {band: 0.05}}
  amplitude: 0.5
  duration: 40.0

# The ROM order is the final design of the design loop (design_loop: {iterations: 10}) started at
# r = 60; larger orders track closer but fail σ_min(I + L) ≥ 0.5 (docs/notes.md).
rom:                               # the 306 modal states (153 oscillators) of largest H∞ contribution
  plugin: modal_truncation
  params: {order: 306}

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
