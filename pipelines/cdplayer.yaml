# CD player (SLICOT, N = 120, m = p = 2): radial tracking — a unit step on both outputs.
# Data: AURORA_DATA_DIR, or `data_dir:` here, else downloaded into the user cache.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/cdplayer.yaml --out out/cdplayer
name: cdplayer
description: CD player radial tracking with a POD-Galerkin ROM and LQR (paper Table 1).

system:
  plugin: cdplayer                 # Ts = 1 ms (f_s ≥ 20 f_max), |u| ≤ 0.01, τ_dom = 4.4 s

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5                   # fraction of the input limit

rom:
  plugin: pod_galerkin
  params: {order: 10}               # the 0.995-energy POD keeps only the dominant mode (r = 2)

control:
  plugin: lqr
  params: {rho: 1.0e-3, integral: true, estimator: kalman}

evaluation:
  reference: {kind: step, amplitude: 1.0, start: 0.5}
  scenarios:                       # ±20 % mass and damping (paper Sec. 4)
    - {name: nominal}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
