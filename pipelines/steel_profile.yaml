# Steel profile cooling (Oberwolfach rail, E ẋ = A x + B u): thermal regulation of the six
# sensor temperatures to a common set-point step. refinement 1357 keeps the run short;
# the paper's N = 5177 is `refinement: 5177` (Ts becomes 0.5 s; expect minutes, not seconds).
# τ_dom = 15.5 h, so the horizons are set explicitly (the LQR closed loop is much faster).
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/steel_profile.yaml --out out/steel
name: steel_profile
description: Steel profile thermal regulation with a POD-Galerkin ROM and LQR (paper Table 1).

system:
  plugin: steel_profile
  params: {refinement: 1357}       # Ts = 2 s, |u| ≤ 2e4 (scaled units)

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5
  duration: 6000.0                 # seconds (3 000 samples)

rom:
  plugin: pod_galerkin
  params: {energy: 0.9999}

control:
  plugin: lqr
  params: {rho: 1.0, integral: true, estimator: kalman}   # smaller ρ saturates the nozzles (windup)

evaluation:
  duration: 6000.0
  reference: {kind: step, amplitude: 1.0, start: 100.0}
  scenarios:                       # ±20 % thermal conductivity (paper Sec. 4)
    - {name: nominal}
    - {name: conductivity+20pct, perturbation: {conductivity: 1.2}}
    - {name: conductivity-20pct, perturbation: {conductivity: 0.8}}
