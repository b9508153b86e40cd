# Building (SLICOT "build", N = 48, m = p = 1): vibration suppression. The output is a floor
# velocity (zero DC gain: a step reference is ill-posed), so the scenario is regulation: y → 0
# under a band-limited random force entering at the actuator channel (Gaussian, held 0.1 s,
# σ = 0.3 × input limit). J_track is then reported relative to the open loop under the same
# disturbance (j_track_kind: relative_to_open_loop; 100 % = no better than no control).
# AURORA's design: balanced truncation + LQR (Bryson-weighted R), Kalman filter, no integrator;
# the expert baseline of the comparison tables is pipelines/expert/building.yaml.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/building.yaml --out out/building
name: building
description: Building vibration suppression with a balanced-truncation ROM and LQR (paper Table 1).

system:
  plugin: building                 # Ts = 2 ms, τ_dom = 3.8 s

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5

rom:
  plugin: balanced_truncation

control:
  plugin: lqr
  params: {rho: 1.0e-2, input_weighting: limits, integral: false, estimator: kalman, measurement_noise: 0.3}

evaluation:
  duration: 40.0
  reference: {kind: step, amplitude: 0.0}
  disturbance: {kind: noise, amplitude: 0.3, period: 0.1, channel: input}
  scenarios:                       # 4 disturbance realisations (seeds), ±20 % mass and damping
    - {name: nominal-1, seed: 0}
    - {name: nominal-2, seed: 1}
    - {name: nominal-3, seed: 2}
    - {name: nominal-4, seed: 3}
    - {name: mass+20pct, seed: 4, perturbation: {mass: 1.2}}
    - {name: mass-20pct, seed: 5, perturbation: {mass: 0.8}}
    - {name: damping+20pct, seed: 6, perturbation: {damping: 1.2}}
    - {name: damping-20pct, seed: 7, perturbation: {damping: 0.8}}
