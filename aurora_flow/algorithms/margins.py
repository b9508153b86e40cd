"""Robustness margins of discrete state-feedback / observer-based loops.

Hand-written because the loop transfer for the controller structures used here (where the
loop is broken and with which sign) is not something a library can guess, and because
python-control's ``stability_margins`` (0.10) misses phase crossovers at the Nyquist
frequency of discrete loops and converts to ill-conditioned polynomials (see
:func:`siso_margins`; the tests compare against it where it is reliable). The MIMO measure
is the paper's return-difference check, min_ω σ_min(I + L(e^{jωTs})) > 0.5.

Loop conventions (negative feedback, closed loop (I + L)⁻¹):
- state feedback u = −K x on x_{k+1} = Ad x + Bd u, broken at the plant input:
  L(z) = K (zI − Ad)⁻¹ Bd   (m × m);
- observer-based feedback u = −K x̂ with the predictor observer
  x̂_{k+1} = Ad x̂ + Bd u + Lo (y − Cd x̂), i.e. the controller y ↦ −u is
  C(z) = K (zI − Ad + Bd K + Lo Cd)⁻¹ Lo and the plant G(z) = Cd (zI − Ad)⁻¹ Bd:
  at the input L_i(z) = C(z) G(z) (m × m); at the output L_o(z) = G(z) C(z) (p × p).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aurora_flow.algorithms.frequency import discrete_frequency_response
from aurora_flow.algorithms.metrics import continuous_eigenvalues

__all__ = [
    "SISOMargins",
    "discrete_loop_frd",
    "filter_loop_state_space",
    "frequency_grid",
    "loop_state_space",
    "mimo_min_singular_value",
    "siso_margins",
]


@dataclass(frozen=True)
class SISOMargins:
    """Classical SISO margins of a loop L (negative feedback).

    Attributes:
        gain_margin_db: 20 log10(1/|L|) at the phase crossover (inf if none).
        phase_margin_deg: 180° + ∠L at the gain crossover (inf if |L| never crosses 1).
        phase_crossover: rad/s where ∠L = −180° (nan if none).
        gain_crossover: rad/s where |L| = 1 (nan if none).
        stability_margin: min_ω |1 + L| (distance of the Nyquist curve to −1).
    """

    gain_margin_db: float
    phase_margin_deg: float
    phase_crossover: float
    gain_crossover: float
    stability_margin: float


def loop_state_space(
    Ad: np.ndarray,
    Bd: np.ndarray,
    K: np.ndarray,
    *,
    Cd: np.ndarray | None = None,
    L_obs: np.ndarray | None = None,
    break_at: str = "input",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space realization (A_L, B_L, C_L, D_L) of the loop transfer (module docstring).

    Without ``L_obs``: L(z) = K (zI − Ad)⁻¹ Bd, realization (Ad, Bd, K, 0) (``Cd`` unused).
    With ``L_obs`` (and ``Cd``): the series connection of plant and observer-based
    controller, order 2n, broken at ``"input"`` (m × m) or ``"output"`` (p × p).

    Shapes: Ad (n, n), Bd (n, m), K (m, n), Cd (p, n), L_obs (n, p). Cost: O(n²).
    """
    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    n = A.shape[0]
    B = np.asarray(Bd, dtype=float).reshape(n, -1)
    m = B.shape[1]
    K = np.asarray(K, dtype=float).reshape(m, n)
    if L_obs is None:
        if break_at != "input":
            raise ValueError("state feedback is only broken at the plant input")
        return A, B, K, np.zeros((m, m))
    if Cd is None:
        raise ValueError("Cd is required for an observer-based loop")
    C = np.atleast_2d(np.asarray(Cd, dtype=float))
    p = C.shape[0]
    Lo = np.asarray(L_obs, dtype=float).reshape(n, p)
    Ac = A - B @ K - Lo @ C  # controller: xc+ = Ac xc + Lo y,  out = K xc (fed back as −u)
    if break_at == "input":  # in: u → plant (x) → y → controller → K xc
        AL = np.block([[A, np.zeros((n, n))], [Lo @ C, Ac]])
        BL = np.vstack([B, np.zeros((n, m))])
        CL = np.hstack([np.zeros((m, n)), K])
        return AL, BL, CL, np.zeros((m, m))
    if break_at == "output":  # in: y → controller → K xc → plant → C x
        AL = np.block([[Ac, np.zeros((n, n))], [B @ K, A]])
        BL = np.vstack([Lo, np.zeros((n, p))])
        CL = np.hstack([np.zeros((p, n)), C])
        return AL, BL, CL, np.zeros((p, p))
    raise ValueError(f"break_at must be 'input' or 'output', got {break_at!r}")


def filter_loop_state_space(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray,
    K: np.ndarray,
    M: np.ndarray,
    *,
    A_est: np.ndarray | None = None,
    B_est: np.ndarray | None = None,
    C_est: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Loop broken at the plant input for u = −K ŝ with a current-form (filter) estimator.

    Plant x_{k+1} = Ad x + Bd v, y = Cd x. Estimator on the model (A_e, B_e, C_e) (default:
    the plant's): ŝ_k = (I − M C_e) ξ_k + M y_k, ξ_{k+1} = A_e ŝ_k + B_e u_k (ξ the prior),
    u = −K ŝ (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, §8.3, current
    estimator). With the loop output −u = K ŝ and states [x; ξ]:

        A_L = [[Ad, 0], [(A_e − B_e K) M Cd, (A_e − B_e K)(I − M C_e)]],
        B_L = [Bd; 0],  C_L = [K M Cd, K (I − M C_e)],  D_L = 0.

    A model with extra (e.g. disturbance) states is passed as A_e (q, q), B_e (q, m), C_e (p, q).
    Shapes: Ad (n, n), Bd (n, m), Cd (p, n), K (m, q), M (q, p) → A_L (n+q, n+q), B_L (n+q, m),
    C_L (m, n+q), D_L (m, m). Cost: O((n + q)² p).
    """
    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    n = A.shape[0]
    B = np.asarray(Bd, dtype=float).reshape(n, -1)
    C = np.atleast_2d(np.asarray(Cd, dtype=float))
    m, p = B.shape[1], C.shape[0]
    Ae = A if A_est is None else np.atleast_2d(np.asarray(A_est, dtype=float))
    q = Ae.shape[0]
    Be = B if B_est is None else np.asarray(B_est, dtype=float).reshape(q, m)
    Ce = C if C_est is None else np.asarray(C_est, dtype=float).reshape(p, q)
    K = np.asarray(K, dtype=float).reshape(m, q)
    M = np.asarray(M, dtype=float).reshape(q, p)
    I_MC = np.eye(q) - M @ Ce
    Acl_e = Ae - Be @ K
    AL = np.block([[A, np.zeros((n, q))], [Acl_e @ M @ C, Acl_e @ I_MC]])
    BL = np.vstack([B, np.zeros((q, m))])
    CL = np.hstack([K @ M @ C, K @ I_MC])
    return AL, BL, CL, np.zeros((m, m))


def discrete_loop_frd(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray | None,
    K: np.ndarray,
    Ts: float,
    omegas: np.ndarray,
    *,
    L_obs: np.ndarray | None = None,
    break_at: str = "input",
    chunk: int = 256,
) -> np.ndarray:
    """Loop frequency response L(e^{jωTs}) on a grid, see :func:`loop_state_space`.

    Evaluates C_L (zI − A_L)⁻¹ B_L + D_L at z = exp(jωTs) for each ω (rad/s) with batched
    LU solves, ``chunk`` frequencies at a time to bound memory at chunk·n_L² complex numbers.

    Shapes: omegas (F,) → (F, k, k), k = m (input) or p (output). Cost: O(F n_L³).
    """
    AL, BL, CL, DL = loop_state_space(Ad, Bd, K, Cd=Cd, L_obs=L_obs, break_at=break_at)
    return discrete_frequency_response(AL, BL, CL, DL, Ts, omegas, chunk=chunk)


def mimo_min_singular_value(L_frd: np.ndarray) -> float:
    """min over the grid of σ_min(I + L(e^{jωTs})) (paper: > 0.5 for MIMO plants).

    By Proposition 1 (small gain) this is the stability margin γ = ‖(I + L)⁻¹‖∞⁻¹ sampled on
    the grid; a grid minimum over-estimates the true infimum, so use a grid that resolves the
    loop's resonances (:func:`frequency_grid`). Shapes: L_frd (F, k, k) → float.
    Cost: O(F k³).
    """
    Lf = np.asarray(L_frd)
    if Lf.ndim == 1:
        Lf = Lf[:, None, None]
    if Lf.ndim != 3 or Lf.shape[1] != Lf.shape[2]:
        raise ValueError(f"L_frd must have shape (F, k, k), got {Lf.shape}")
    sv = np.linalg.svd(np.eye(Lf.shape[1]) + Lf, compute_uv=False)
    return float(sv[:, -1].min())


def siso_margins(
    A_L: np.ndarray,
    B_L: np.ndarray,
    C_L: np.ndarray,
    D_L: np.ndarray,
    Ts: float,
    *,
    n_grid: int = 2000,
) -> SISOMargins:
    """Gain/phase margins of a SISO discrete loop L(z) = C_L (zI − A_L)⁻¹ B_L + D_L.

    Crossings are bracketed on a grid over (0, π/Ts] — :func:`frequency_grid` from the
    loop's poles (log z / Ts) merged with a uniform grid — and refined by Brent's method on
    the exact response: gain crossovers |L| = 1, phase crossovers Im L = 0 with Re L < 0.
    The points z = 1 (ω = 0) and z = −1 (ω = π/Ts), where every real loop is real, are
    checked exactly; a phase crossover at Nyquist is the normal case for low-order discrete
    loops (L = k b / (z − a): GM = (1 + a) / (k b)). GM is the crossing with gain margin
    closest to 1 (|log GM| smallest), PM the smallest in magnitude, as python-control's
    ``stability_margins`` reports them; that function is not used because (0.10) it skips
    ω = π/Ts and goes through transfer-function polynomials that are ill-conditioned for
    ROM-sized loops. The stability margin min |1 + L| is the grid minimum, refined locally.

    Pass the output of :func:`loop_state_space`. Shapes: A_L (n, n), B_L (n, 1),
    C_L (1, n), D_L (1, 1). Cost: O(n_grid n³) (batched solves) plus O(n³) per refinement.
    """
    from scipy.optimize import brentq, minimize_scalar

    AL = np.atleast_2d(np.asarray(A_L, dtype=float))
    BL = np.asarray(B_L, dtype=float).reshape(AL.shape[0], -1)
    CL = np.asarray(C_L, dtype=float).reshape(-1, AL.shape[0])
    DL = np.asarray(D_L, dtype=float).reshape(CL.shape[0], BL.shape[1])
    if BL.shape[1] != 1 or CL.shape[0] != 1:
        raise ValueError("siso_margins needs a single-input single-output loop")
    w_nyq = np.pi / Ts

    def L(w: float) -> complex:
        return complex(discrete_frequency_response(AL, BL, CL, DL, Ts, [w])[0, 0, 0])

    poles = continuous_eigenvalues(np.linalg.eigvals(AL), Ts)
    poles = poles[np.isfinite(poles)]
    w_lo = w_nyq * 1e-6
    if np.any(np.abs(poles) > 0):
        w_lo = min(w_lo, np.abs(poles[np.abs(poles) > 0]).min() * 1e-2)
    grid = np.unique(
        np.concatenate(
            [
                frequency_grid(poles=poles, w_min=w_lo, Ts=Ts, n=n_grid),
                np.linspace(w_lo, w_nyq, n_grid),
            ]
        )
    )
    resp = discrete_frequency_response(AL, BL, CL, DL, Ts, grid)[:, 0, 0]

    gms, w_pcs, pms, w_gcs = [], [], [], []
    mag1 = np.abs(resp) - 1.0
    for i in np.flatnonzero(np.sign(mag1[:-1]) * np.sign(mag1[1:]) < 0):
        wc = brentq(lambda w: abs(L(w)) - 1.0, grid[i], grid[i + 1], xtol=1e-12 * grid[i + 1])
        pms.append(float(np.degrees(np.angle(-L(wc)))))
        w_gcs.append(wc)
    im = resp.imag[:-1]  # the Nyquist point is handled exactly below
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        wp = brentq(lambda w: L(w).imag, grid[i], grid[i + 1], xtol=1e-12 * grid[i + 1])
        Lp = L(wp)
        if Lp.real < 0:
            gms.append(1.0 / abs(Lp))
            w_pcs.append(wp)
    sm_values = [float(np.min(np.abs(1.0 + resp)))]
    for z, w in ((1.0, 0.0), (-1.0, w_nyq)):
        M = z * np.eye(AL.shape[0]) - AL
        if np.linalg.cond(M) > 1e14:  # pole on the unit circle at z: L infinite there
            continue
        Lz = float((CL @ np.linalg.solve(M, BL) + DL)[0, 0])
        sm_values.append(abs(1.0 + Lz))
        if Lz < 0:
            gms.append(1.0 / abs(Lz))
            w_pcs.append(w)
    k = int(np.argmin(np.abs(1.0 + resp)))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if hi > lo:
        ref = minimize_scalar(lambda w: abs(1.0 + L(w)), bounds=(lo, hi), method="bounded")
        sm_values.append(float(ref.fun))

    if gms:
        i = int(np.argmin(np.abs(np.log(gms))))
        gm_db, w_pc = 20.0 * np.log10(gms[i]), float(w_pcs[i])
    else:
        gm_db, w_pc = float("inf"), float("nan")
    if pms:
        j = int(np.argmin(np.abs(pms)))
        pm_deg, w_gc = pms[j], float(w_gcs[j])
    else:
        pm_deg, w_gc = float("inf"), float("nan")
    return SISOMargins(
        gain_margin_db=float(gm_db),
        phase_margin_deg=float(pm_deg),
        phase_crossover=w_pc,
        gain_crossover=w_gc,
        stability_margin=float(min(sm_values)),
    )


def frequency_grid(
    *,
    poles: np.ndarray | None = None,
    w_min: float | None = None,
    w_max: float | None = None,
    Ts: float | None = None,
    n: int = 400,
    decades: float = 2.0,
) -> np.ndarray:
    """Logarithmic frequency grid (rad/s), refined at the poles' natural frequencies.

    Range: [w_min, w_max] when given; otherwise from ``poles`` (continuous-time; for discrete
    poles z use log(z)/Ts first): w_min = 10^−decades · min |p| (nonzero), w_max =
    10^decades · max |p|. With ``Ts``, w_max is capped at the Nyquist frequency π/Ts, which
    is included. The natural frequencies |p| and damped frequencies |Im p| inside the range
    are added, so lightly damped resonances are not stepped over.

    Shapes: poles (k,) → grid (≈ n + 2k,) sorted, unique. Cost: O(n + k log k).
    """
    mags = np.zeros(0)
    if poles is not None:
        p = np.asarray(poles, dtype=complex).ravel()
        mags = np.concatenate([np.abs(p), np.abs(p.imag)])
        mags = mags[mags > 0]
    if w_min is None:
        if not mags.size:
            raise ValueError("give w_min or nonzero poles")
        w_min = mags.min() * 10.0 ** (-decades)
    if w_max is None:
        if mags.size:
            w_max = mags.max() * 10.0**decades
        elif Ts is not None:
            w_max = np.pi / Ts
        else:
            raise ValueError("give w_max, poles or Ts")
    if Ts is not None:
        w_max = min(w_max, np.pi / Ts)
    if not 0 < w_min < w_max:
        raise ValueError(f"need 0 < w_min < w_max, got {w_min}, {w_max}")
    grid = np.logspace(np.log10(w_min), np.log10(w_max), n)
    extra = mags[(mags >= w_min) & (mags <= w_max)]
    return np.unique(np.concatenate([grid, extra, [w_max]]))
