# Expert static baseline (paper "Expert Baselines"): POD-Galerkin + linear MPC (input box hard, Clarabel, LQR fallback). Supervision off;
# the GS / RLS-A columns use the same file with `supervision.mode: gain_scheduled | rls`.
# Steel profile cooling (Oberwolfach rail, E ẋ = A x + B u): thermal regulation of the
# level output y0 (C row 3x59 − x3 − x21) to a set-point step while holding the five temperature
# differences y1..y5 at 0 (a common set-point on all six asks for five unit gradients and lies
# 45 % in the weakest DC direction, σ₆/σ₁ = 3e-4; see pipelines/steel_profile.yaml).
# refinement 1357 keeps the run short;
# the paper's N = 5177 is `refinement: 5177` (Ts becomes 0.5 s; expect minutes, not seconds).
# τ_dom = 15.5 h and its slowest modes are nearly uncontrollable, so the evaluation runs 2e5 s
# (3.6 τ_dom), as pipelines/steel_profile.yaml explains.
# 8 scenarios: 4 nominal (noise seeds, set-point ±1 / ±0.5) and ±20 % conductivity (2 seeds each).
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/expert/steel_profile.yaml --out out/expert-steel
name: expert-steel_profile
description: Steel profile thermal regulation with a POD-Galerkin ROM and linear MPC (paper Table 1).

system:
  plugin: steel_profile
  params: {refinement: 1357}       # Ts = 2 s, |u| ≤ 2e4 (scaled units)

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5
  duration: 6000.0                 # seconds (3 000 samples)

rom:
  plugin: pod_galerkin
  params: {order: 20}              # r = 20 as the paper's rail benchmark

control:
  plugin: linear_mpc               # offset-free (output-disturbance Kalman filter); Np = 20, Nc = 5 keep the
  params: {rho: 1.0, estimator: kalman, disturbance: output, horizon: 20, control_horizon: 5}  # 24 000 QPs short

evaluation:
  duration: 200000.0               # 3.6 τ_dom; 100 000 samples
  reference: {kind: step, amplitude: [1.0, 0, 0, 0, 0, 0], start: 100.0}
  noise_std: 0.01
  scenarios:
    - {name: nominal-1, seed: 0}
    - {name: nominal-2, seed: 1, reference: {kind: step, amplitude: [-1.0, 0, 0, 0, 0, 0], start: 100.0}}
    - {name: nominal-3, seed: 2, reference: {kind: step, amplitude: [0.5, 0, 0, 0, 0, 0], start: 100.0}}
    - {name: nominal-4, seed: 3, reference: {kind: step, amplitude: [-0.5, 0, 0, 0, 0, 0], start: 100.0}}
    - {name: conductivity+20pct-a, seed: 4, perturbation: {conductivity: 1.2}}
    - {name: conductivity+20pct-b, seed: 5, perturbation: {conductivity: 1.2}, reference: {kind: step, amplitude: [-1.0, 0, 0, 0, 0, 0], start: 100.0}}
    - {name: conductivity-20pct-a, seed: 6, perturbation: {conductivity: 0.8}}
    - {name: conductivity-20pct-b, seed: 7, perturbation: {conductivity: 0.8}, reference: {kind: step, amplitude: [-1.0, 0, 0, 0, 0, 0], start: 100.0}}
