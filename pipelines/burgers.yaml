# A nonlinear PDE end to end: the controlled 1-D viscous Burgers equation (N = 1000 states),
# a POD-DEIM ROM (cost independent of N), offset-free nonlinear MPC on it (CasADi, real-time
# iteration), evaluated in closed loop on the full nonlinear model: 4 nominal scenarios
# (references of different size and shape) and 4 at ±20 % viscosity.
#   aurora run pipelines/burgers.yaml --out out/
# Supervised (add `supervision: {mode: aurora}`; an evaluation of ≥ 16 s calibrates τ) and the
# routing experiment: aurora faults pipelines/burgers.yaml --category all --seeds 1
name: burgers-nmpc
description: Velocity regulation of a viscous Burgers flow with four actuators and four sensors.

system:
  plugin: burgers
  params: {n: 1000, viscosity: 0.05}        # ν₀ in m²/s; |u| ≤ 1, Ts = 25 ms

data:
  excitation: {plugin: multisine}
  amplitude: 0.5                            # fraction of the input limit
  validation_experiments: 15                # the nonlinear ROM is validated on 15 unseen runs

rom:
  plugin: pod_deim
  params: {order: 12, deim_order: 12}

control:
  plugin: nonlinear_mpc
  params: {horizon: 20, mode: rti, rho: 0.1}

evaluation:
  duration: 10.0
  reference: {kind: step, amplitude: 0.5, start: 0.5}
  noise_std: 0.002
  scenarios:
    - {name: nominal}
    - {name: nominal-small, reference: {kind: step, amplitude: 0.25, start: 0.5}}
    - {name: nominal-large, reference: {kind: step, amplitude: 0.8, start: 0.5}}
    - {name: nominal-sine, reference: {kind: sine, amplitude: 0.3, period: 5.0, start: 0.5}}
    - {name: viscosity-20pct, perturbation: {viscosity: 0.8}}
    - {name: viscosity+20pct, perturbation: {viscosity: 1.2}}
    - {name: viscosity-20pct-large, perturbation: {viscosity: 0.8}, reference: {kind: step, amplitude: 0.8, start: 0.5}}
    - {name: viscosity+20pct-large, perturbation: {viscosity: 1.2}, reference: {kind: step, amplitude: 0.8, start: 0.5}}
