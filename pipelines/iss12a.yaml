# ISS component 12A (SLICOT, N = 1412, m = p = 3): robust attitude tracking — rate outputs,
# slow sine references (period 50 s), no integrator; horizons shortened as for iss1r
# (τ_dom = 485 s). Dense ZOH of N = 1412 is used by the simulator (N ≤ 1500).
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/iss12a.yaml --out out/iss12a
name: iss12a
description: ISS 12A robust attitude-rate tracking with a POD-Galerkin ROM and LQR (paper Table 1).

system:
  plugin: iss12a                   # Ts = 10 ms

data:
  excitation: {plugin: prbs, params: {band: 0.05}}   # band 0.1 gives κ ≈ 1.0e3 (check limit) at 40 s
  amplitude: 0.5
  duration: 40.0                   # seconds (4 000 samples; N = 1412 dense steps are the cost)

rom:
  plugin: pod_galerkin
  params: {order: 20}              # the 0.9999-energy basis (r ≈ 74 for 1R) saturates the LQR

control:
  plugin: lqr
  params: {rho: 1.0e-6, integral: false, estimator: kalman}

evaluation:
  duration: 60.0
  reference: {kind: sine, amplitude: 1.0, start: 0.0, period: 50.0}
  scenarios:
    - {name: nominal}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
