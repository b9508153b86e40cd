# The embedded default: 2-D heat plate (N = 2500), POD-Galerkin ROM, LQR with a Kalman
# filter, evaluated in closed loop on the full model at nominal and ±20 % conductivity.
# Runs offline in well under a minute:  aurora run demo --out out/  (shipped in the package)
name: heat2d-demo
description: Thermal regulation of a plate with four heaters (vertical slice of AURORA).

system:
  plugin: heat2d
  params: {n: 50, conductivity: 0.01}      # N = n² states; κ₀ in m²/s

data:
  excitation: {plugin: auto}                # the Central Agent matches it to the ROM (PRBS for POD)
  amplitude: 0.5                            # fraction of the input limit
  seed: 0
  validation_seed: 1

rom:
  plugin: pod_galerkin
  params: {energy: 0.995}                   # paper: ≥ 99.5 % snapshot energy

control:
  plugin: lqr
  # R = ρI; integral action weighted by integral_weight·diag(1/Var(y)); the Kalman filter's
  # measurement noise (relative to RMS y) sets how much it trusts the ROM (robustness margin).
  params: {rho: 1.0, integral: true, integral_weight: 100.0, estimator: kalman, measurement_noise: 0.3}

evaluation:
  reference: {kind: step, amplitude: 1.0, start: 1.0}   # +1 K at every sensor
  noise_std: 0.005
  scenarios:
    - {name: nominal}
    - {name: conductivity-20pct, perturbation: {conductivity: 0.8}}
    - {name: conductivity+20pct, perturbation: {conductivity: 1.2}}
