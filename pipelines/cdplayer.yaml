# CD player (SLICOT, N = 120, m = p = 2): radial tracking — a unit step on both outputs.
# AURORA's design: balanced truncation (r = 14) + LQR with integral action, the final design of
# the design loop (design_loop: {iterations: 10}) started at r = 9, ρ = 1e-3, where R = ρ I
# against inputs of 1e-2 left the LQR at its cheap-control limit (J_track 5.31 % → 2.47 %,
# every check passing; docs/notes.md). The expert baseline of the comparison tables is
# pipelines/expert/cdplayer.yaml (r = 6).
# 8 scenarios: 4 nominal (measurement-noise seeds 0-3, reference ±1 / ±0.5) and ±20 % mass, damping.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/cdplayer.yaml --out out/cdplayer
name: cdplayer
description: CD player radial tracking with a balanced-truncation ROM and LQR (paper Table 1).

system:
  plugin: cdplayer                 # Ts = 1 ms (f_s ≥ 20 f_max), |u| ≤ 0.01, τ_dom = 4.4 s

data:                              # BT needs no data; the LQR weight Q_x = diag(1/Var x) does
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5                   # fraction of the input limit

rom:
  plugin: balanced_truncation
  params: {order: 14}              # rel_tol 1e-4 gives r = 9; at r = 6 the healthy ROM residual ρ̄_w is ≈ 0.11 (indeterminate zone)

control:
  plugin: lqr
  params: {rho: 1073741.824, integral: true, estimator: kalman}   # R = ρ I, ρ = 1e-3·4¹⁵ (the loop's search)

evaluation:
  reference: {kind: step, amplitude: 1.0, start: 0.5}
  noise_std: 0.01                  # measurement noise, × max |y_ref|
  scenarios:
    - {name: nominal-1, seed: 0}
    - {name: nominal-2, seed: 1, reference: {kind: step, amplitude: -1.0, start: 0.5}}
    - {name: nominal-3, seed: 2, reference: {kind: step, amplitude: 0.5, start: 0.5}}
    - {name: nominal-4, seed: 3, reference: {kind: step, amplitude: -0.5, start: 0.5}}
    - {name: mass+20pct, seed: 4, perturbation: {mass: 1.2}}
    - {name: mass-20pct, seed: 5, perturbation: {mass: 0.8}}
    - {name: damping+20pct, seed: 6, perturbation: {damping: 1.2}}
    - {name: damping-20pct, seed: 7, perturbation: {damping: 0.8}}
