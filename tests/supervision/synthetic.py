"""Synthetic closed loops with a known degradation source, for the supervision tests.

The full model is the ROM lifted by an orthonormal basis plus a stable orthogonal complement:
x = Φ r + Φ⊥ z, A = Φ A_r Φᵀ + 0.7 Φ⊥Φ⊥ᵀ, B = Φ B_r, C = C_r Φᵀ + C⊥ Φ⊥ᵀ, so the ROM (A_r, B_r, C_r)
is exact until a fault is injected at step ``k_fault``:
  * "subspace": forcing a·sin(0.3 k) along a fixed direction of span(Φ)⊥ (seen by C⊥);
  * "drift": A_r(k) = A_r + α (k − k_fault) ΔA (ramp; the trajectory stays in span Φ);
  * "saturation": the reference triples, beyond what the fixed actuator limits allow;
  * "unstable": the feedback gain is lost (u = u_ss only) on a plant made open-loop unstable.
Controller: LQR state feedback on the projected state plus steady-state feedforward.
"""

from __future__ import annotations

import numpy as np

from aurora_flow.algorithms.lqr import dlqr, tracking_feedforward
from aurora_flow.supervision.monitor import WindowMetrics, WindowMonitor


def make_system(N: int = 60, r: int = 6, m: int = 2, p: int = 2, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((N, N)))
    Phi, Perp = Q[:, :r], Q[:, r:]
    U, _ = np.linalg.qr(rng.standard_normal((r, r)))
    Ar = U @ np.diag(np.linspace(0.80, 0.95, r)) @ U.T + 0.05 * np.triu(rng.standard_normal((r, r)), 1)
    Br = rng.standard_normal((r, m))
    Cr = rng.standard_normal((p, r))
    Cperp = rng.standard_normal((p, N - r)) / np.sqrt(N - r) * 3.0
    K = dlqr(Ar, Br, np.eye(r), np.eye(m)).K
    Nx, Nu = tracking_feedforward(Ar, Br, Cr)
    dA = rng.standard_normal((r, r))
    dA /= np.linalg.norm(dA, 2)
    w = rng.standard_normal(N - r)
    return dict(Phi=Phi, Perp=Perp, Ar=Ar, Br=Br, Cr=Cr, Cperp=Cperp, K=K, Nx=Nx, Nu=Nu, dA=dA,
                w=w / np.linalg.norm(w), N=N, r=r, m=m, p=p)


def simulate(
    sys: dict,
    fault: str | None,
    *,
    steps: int = 400,
    k_fault: int = 100,
    magnitude: float = 1.0,
    noise: float = 1e-3,
    seed: int = 1,
    monitor_kwargs: dict | None = None,
) -> list[WindowMetrics]:
    """Run the loop with a WindowMonitor attached; return the closed windows' metrics."""
    rng = np.random.default_rng(seed)
    Phi, Perp = sys["Phi"], sys["Perp"]
    Ar, Br, Cr, K, Nx, Nu = sys["Ar"], sys["Br"], sys["Cr"], sys["K"], sys["Nx"], sys["Nu"]
    y_ref0 = np.array([1.0, -0.5])[: sys["p"]]
    u_lim = 1.5 * np.abs(Nu @ y_ref0) + 1e-3
    mon = WindowMonitor(Ar, Br, Cr, Phi, u_max=u_lim, **(monitor_kwargs or {}))
    r, z = Nx @ y_ref0, np.zeros(sys["N"] - sys["r"])
    out: list[WindowMetrics] = []
    for k in range(steps):
        on = fault is not None and k >= k_fault
        y_ref = 3.0 * y_ref0 if on and fault == "saturation" else y_ref0
        x = Phi @ r + Perp @ z
        y = Cr @ r + sys["Cperp"] @ z + noise * rng.standard_normal(sys["p"])
        if on and fault == "unstable":
            u = Nu @ y_ref
        else:
            u = Nu @ y_ref - K @ (r - Nx @ y_ref)
        u = np.clip(u, -u_lim, u_lim)
        met = mon.update(k, x, y, u, y_ref, r_hat=r)
        if met is not None:
            out.append(met)
        A_k = Ar
        if on and fault == "drift":
            A_k = Ar + magnitude * 1e-4 * (k - k_fault) * sys["dA"]
        if on and fault == "unstable":
            A_k = Ar + 0.15 * np.eye(sys["r"])
        r = A_k @ r + Br @ u
        z = 0.7 * z
        if on and fault == "subspace":
            z = z + magnitude * 0.5 * np.sin(0.3 * k) * sys["w"]
    return out
