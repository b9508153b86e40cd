# AURORA's design (the expert baseline of the comparison tables is pipelines/expert/steel_profile.yaml).
# Steel profile cooling (Oberwolfach rail, E ẋ = A x + B u): thermal regulation. The six outputs
# are not six temperatures: the rows of C are 3x59 − x3 − x21 (row sum 1: a temperature level)
# and five temperature DIFFERENCES (row sums 0, e.g. x50 − x42). A common set-point on all six
# (the former reference) asks for five unit gradients and lies 45 % in the weakest DC-gain
# direction (σ(G(0)) = 0.35 … 1.2e-4). The regulation objective here is the physical one: step
# the level output y0 to ±1 / ±0.5 and hold the five differences at 0 (amplitude vectors below;
# e0 is 99.8 % along the strongest DC direction, LS steady-state input ≤ 20 ≪ |u| ≤ 2e4).
# refinement 1357 keeps the run short; the paper's N = 5177 is `refinement: 5177` (Ts 0.5 s).
# Horizon: τ_dom = 15.5 h, and the slowest thermal modes (τ = 15.5 h, 9.4 h, 3.1 h) are nearly
# uncontrollable (modal controllability ≈ 2e-4 per unit input), so no design here speeds them up:
# the loop's slowest mode stays at τ ≈ 8.6–25 h. The evaluation therefore runs 2e5 s (3.6 τ_dom), so
# that the transient exclusion (start + 2τ of the loop, capped at half the run) ends inside it; over
# the former 6 000 s (0.11 τ_dom) J_track scored the first 1.7 h of that slow transient (200 %).
# Design: balanced truncation (r = 20, the paper's rail order) + LQR with integral action on the
# ROM DC-gain directions with σᵢ ≥ 1e-2 σ₁ only (integral_rcond): at r = 20 the ROM's weakest DC
# direction has the WRONG sign (ROM −1.7e-4 vs full +1.2e-4; eig(G(0) G_r(0)⁺) ∋ −0.055), so an
# integrator there made the full-order loop unstable (ρ = 1.0000006). ρ = 1e4: the smallest of
# 1, 1e2, 1e3, 1e4 whose σ_min(I + L) passes the 0.5 check (0.019, 0.30, 0.46, 0.65).
# 8 scenarios: 4 nominal (noise seeds, set-point ±1 / ±0.5) and ±20 % conductivity (2 seeds each).
#   AURORA_DATA_DIR=/path/to/benchmarks aurora run pipelines/steel_profile.yaml --out out/steel
name: steel_profile
description: Steel profile thermal regulation with a balanced-truncation ROM and LQR (paper Table 1).

system:
  plugin: steel_profile
  params: {refinement: 1357}       # Ts = 2 s, |u| ≤ 2e4 (scaled units)

data:
  excitation: {plugin: prbs, params: {band: 0.2}}
  amplitude: 0.5
  duration: 6000.0                 # seconds (3 000 samples)

rom:
  plugin: balanced_truncation
  params: {order: 20}

control:
  plugin: lqr
  params: {rho: 1.0e4, integral: true, integral_rcond: 1.0e-2, estimator: kalman}

evaluation:
  duration: 200000.0               # 3.6 τ_dom (header); 100 000 samples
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
