# Building (SLICOT "build", N = 48, m = p = 1): vibration suppression. The output is a floor
# velocity (zero DC gain), so the reference is a slow sine (period 10 s, below the first
# resonance) rather than a step, and the LQR has no integrator (it could not act at s = 0).
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/building.yaml --out out/building
name: building
description: Building vibration suppression with a POD-Galerkin ROM and LQR (paper Table 1).

system:
  plugin: building                 # Ts = 2 ms, τ_dom = 3.8 s, |u| sized for the unit sine

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5                   # fraction of the input limit

rom:
  plugin: pod_galerkin
  params: {energy: 0.9999}

control:
  plugin: lqr
  params: {rho: 1.0e-6, integral: false, estimator: kalman}

evaluation:
  reference: {kind: sine, amplitude: 1.0, start: 0.0, period: 10.0}
  scenarios:                       # ±20 % mass and damping (paper Sec. 4)
    - {name: nominal}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
