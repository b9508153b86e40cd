# ISS component 1R (SLICOT, N = 270, m = p = 3): attitude tracking. The outputs are angular
# rates (zero DC gain), so each follows a slow sine (period 50 s, below the first flexible
# mode at 0.62 rad/s); no integrator. τ_dom = 321 s would make the default horizons
# (10 τ_dom of data, 12 τ_dom of evaluation) 3 000+ s at Ts = 5 ms — they are shortened here.
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/iss1r.yaml --out out/iss1r
name: iss1r
description: ISS 1R attitude-rate tracking with a POD-Galerkin ROM and LQR (paper Table 1).

system:
  plugin: iss1r                    # Ts = 5 ms (f_s ≥ 20 f_max)

data:
  excitation: {plugin: prbs, params: {band: 0.1}}
  amplitude: 0.5
  duration: 100.0                  # seconds (20 000 samples)

rom:
  plugin: pod_galerkin
  params: {order: 20}              # the 0.9999-energy basis (r ≈ 74 for 1R) saturates the LQR

control:
  plugin: lqr
  params: {rho: 1.0e-6, integral: false, estimator: kalman}

evaluation:
  duration: 150.0
  reference: {kind: sine, amplitude: 1.0, start: 0.0, period: 50.0}
  scenarios:
    - {name: nominal}
    - {name: mass+20pct, perturbation: {mass: 1.2}}
    - {name: mass-20pct, perturbation: {mass: 0.8}}
    - {name: damping+20pct, perturbation: {damping: 1.2}}
    - {name: damping-20pct, perturbation: {damping: 0.8}}
