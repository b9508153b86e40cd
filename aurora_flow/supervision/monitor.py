"""Online windowed monitoring for supervisory adaptation (paper Sec. 4.4, Algorithm 1 Phase 2).

Over a window of W samples (W = 50, 80 % overlap: one closes every hop = W(1 − overlap) samples,
docs/readings.md §6), one sample every M control steps (the stride; k: every control step, j:
the samples):

* ē_w  = mean_k ‖W_y(y_k − y_ref,k)‖ / ‖W_y y_ref,k‖              normalized tracking error
* ρ̄_w  = mean_k ‖y_k − ŷ_k‖ / ‖y_k‖                               normalized ROM residual
* s̄_w  = |{i : |u_i,k| > 0.95 |limit_i| at some k}| / m           saturation index
* ρ̂_w  = max|λ(M̂)|^{1/(L M)}, r_{j+L} − r̄₊ ≈ M̂ (r_j − r̄) (LS)    closed-loop radius
* rank(X_recent) (noise-aware) and θ_prin(span[Φ, H], span X_recent)  subspace diagnostics

**Residual (docs/readings.md §3).** ŷ_k is the ROM's open-loop prediction over the window,
anchored at Ψᵀx of its first sample and driven by the applied inputs: r̂_{k+1} = A_d r̂_k + B_d u_k
for a :class:`~aurora_flow.contracts.LinearROM`, r̂_{k+1} = step(r̂_k, u_k) and ŷ = output(r̂)
for any other ROM (:meth:`WindowMonitor.for_rom`). So the residual holds both terms of the
paper's proof (the state outside span Φ and the ROM's own error), and saturation does not enter
it: what separates C3 from C1/C2. A diverged prediction scores +∞.

**Stride.** A window spans W·M control steps, so a prediction can drift and ρ̂_w sees motion at
fine sample times, while buffers and window work stay sized by W; ē_w, s̄_w and ρ̄_w still use
every step.

**Subspace (docs/readings.md §4).** The last W snapshots sit in a ring with their Gram matrix;
rank and principal angles come from its eigen-decomposition, O(W³ + W r²) instead of an
O(N W²) SVD. H: the directions the healthy loop occupied outside span Φ
(:meth:`set_healthy_snapshots`), empty for an orthogonal ROM that holds the healthy trajectory.

**Radius.** r_{k+L} is regressed on [r_k; y_ref,k] with an intercept over the dominant
directions of the centred motion, L = min(hop, W/5) (over L steps the signal grows ∝ L, the
noise ∝ √L); pairs across a change of y_ref are left out; a window with too little motion
reports NaN. It uses the measured r_k and y_ref only, so for a nonlinear ROM it estimates the
radius of the closed loop linearized along the window's trajectory (the paper's proxy).

**Cost.** O(r² + p r + m) per step with a linear ROM, ⌈W/hop⌉ ROM steps with another, plus
O(N (W + r)) per snapshot block; the window work runs every hop blocks
(benchmarks/bench_monitor.py).

Hand-written: no library monitors these windowed metrics; the numerics are numpy/scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import lapack

from aurora_flow.algorithms.subspace import directions_outside, rank_threshold
from aurora_flow.contracts import LinearROM

#: Tolerated deviation of ΦᵀΦ from I before Φ is re-orthonormalized for the angle.
_ORTHONORMALITY_TOL = 1e-8
#: Smallest ``rcond`` for which the ρ̂_w directions come from λ(R₀ᵀR₀) (squared singular
#: values, accurate above σ_i/σ₁ ≈ 1e-8) instead of an SVD of R₀.
_GRAM_RCOND_MIN = 1e-6


@dataclass(frozen=True)
class WindowMetrics:
    """Metrics of one closed window.

    index: window counter since the last reset (0-based); step: global step of its last control
    step (the last step of its last block);
    order: ROM order r; rank/theta_max: None when the window lacks full-state snapshots;
    theta_max in radians. ē_w and ρ̄_w are NaN when no step of the window had a usable
    normalizer (reference or output identically zero so far).
    """

    index: int
    step: int
    order: int
    e_bar: float
    rho_bar: float
    s_bar: float
    rho_hat: float
    rank: int | None
    theta_max: float | None

    @property
    def theta_deg(self) -> float | None:
        """θ_prin in degrees (None without snapshots)."""
        return None if self.theta_max is None else math.degrees(self.theta_max)

    def to_dict(self) -> dict[str, float | int | None]:
        return {
            "index": self.index, "step": self.step, "order": self.order, "e_bar": self.e_bar,
            "rho_bar": self.rho_bar, "s_bar": self.s_bar, "rho_hat": self.rho_hat,
            "rank": self.rank, "theta_deg": self.theta_deg,
        }


def window_hop(window: int, overlap: float) -> int:
    """Samples between two window closes: max(1, round(W (1 − overlap)))."""
    return max(1, int(round(window * (1.0 - overlap))))


def windows_per_length(window: int, overlap: float) -> int:
    """How many consecutive windows a window length spans, ⌈W / hop⌉: window j and window
    j + windows_per_length share no sample."""
    return -(-int(window) // window_hop(window, overlap))


def _lapack_ok(info: int, what: str) -> None:
    if info != 0:
        raise np.linalg.LinAlgError(f"{what} failed (LAPACK info = {info})")


def _mean0(a: np.ndarray) -> np.ndarray:
    """Column means, as ``a.mean(axis=0)`` (same summation and division) without its wrapper."""
    return np.add.reduce(a, axis=0) / a.shape[0]


def _rom_bases(rom: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(Φ, Ψ) for the monitor of a ROM: Ψ = None (i.e. Φ) when the ROM's left basis is its
    basis, else its left basis; a non-orthonormal Φ without a separate Ψ is its own Ψ."""
    basis = getattr(rom, "basis", None)
    left_basis = getattr(rom, "left_basis", None)
    left = None if left_basis is basis else left_basis
    if basis is not None and left is None and not np.allclose(basis.T @ basis, np.eye(rom.order), atol=1e-8):
        left = basis
    return basis, left


def _mat(a: np.ndarray, name: str) -> np.ndarray:
    A = np.asarray(a, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim != 2 or not np.all(np.isfinite(A)):
        raise ValueError(f"{name} must be a finite 2-D array, got shape {A.shape}")
    return A


class WindowMonitor:
    """Windowed supervisory metrics of a ROM-based closed loop (see the module docstring).

    Args (a ROM object instead of its matrices: :meth:`for_rom`):
        Ad, Bd, Cr: ROM ``r_{k+1} = Ad r_k + Bd u_k``, ``y ≈ Cr r`` — shapes (r, r), (r, m), (p, r).
        basis: (N, r) Φ (lifting basis); needed for snapshots. None: no rank/angle metrics.
        left_basis: (N, r) Ψ with r = Ψᵀx (Petrov–Galerkin); default Ψ = Φ (must then be
            orthonormal).
        window: W ≥ 3 samples; overlap in [0, 1): hop = max(1, round(W (1 − overlap))) samples.
        stride: M ≥ 1 control steps per sample (supervisory sampling period, module docstring):
            a window spans W·M control steps and closes every hop·M steps.
        u_max, u_min: (m,) actuator limits; channel i counts as saturated when
            u_i > frac·u_max,i (u_max,i > 0) or u_i < frac·u_min,i (u_min,i < 0); u_min defaults
            to −u_max. None: s̄_w = 0.
        saturation_frac: the paper's 0.95.
        W_y: (q, p) output weight for ē_w (default identity; 1-D = diagonal).
        snapshot_noise: per-entry noise standard deviation of the snapshots (rank threshold).
        rank_rtol: relative singular-value tolerance for rank(X_recent), in [1e-6, 1).
        rel_floor: a normalizer ‖W_y y_ref,k‖ (resp. ‖y_k‖) is floored at rel_floor times its
            running maximum, so zero crossings do not blow up the ratio; samples taken while the
            running maximum is still ≤ abs_floor are left out of the mean.
        rcond: relative singular-value cut of the ρ̂_w least-squares fit.
        excitation_tol: minimum centred motion (relative to max ‖r_k‖) for a ρ̂_w estimate.
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Cr: np.ndarray,
        basis: np.ndarray | None = None,
        *,
        left_basis: np.ndarray | None = None,
        window: int = 50,
        overlap: float = 0.8,
        u_max: np.ndarray | None = None,
        u_min: np.ndarray | None = None,
        saturation_frac: float = 0.95,
        W_y: np.ndarray | None = None,
        snapshot_noise: float = 0.0,
        rank_rtol: float = 1e-2,
        rel_floor: float = 0.1,
        abs_floor: float = 1e-12,
        rcond: float = 1e-2,
        excitation_tol: float = 3e-2,
        stride: int = 1,
    ) -> None:
        self._configure(
            window=window, overlap=overlap, u_max=u_max, u_min=u_min, saturation_frac=saturation_frac,
            W_y=W_y, snapshot_noise=snapshot_noise, rank_rtol=rank_rtol, rel_floor=rel_floor,
            abs_floor=abs_floor, rcond=rcond, excitation_tol=excitation_tol, stride=stride,
        )
        self.set_rom(Ad, Bd, Cr, basis, left_basis=left_basis)

    @classmethod
    def for_rom(cls, rom: Any, *, n_inputs: int | None = None, **settings: Any) -> WindowMonitor:
        """The monitor of any ROM (:class:`~aurora_flow.contracts.ReducedModel`).

        A :class:`~aurora_flow.contracts.LinearROM` gives exactly
        ``WindowMonitor(rom.Ad, rom.Bd, rom.Cr, rom.basis, left_basis=Ψ, **settings)`` (the
        linear predictions, bit for bit); any other ROM drives the ρ̄_w predictions by
        ``rom.step`` / ``rom.output`` (module docstring, "ROMs"). Ψ follows the rule of
        :meth:`set_reduced_model`. ``n_inputs``: m of a nonlinear ROM when neither ``u_max`` nor
        an input matrix of the ROM tells it. ``settings``: the keyword arguments of the
        constructor except ``left_basis``.
        """
        if "left_basis" in settings:
            raise TypeError("for_rom takes the left basis from the ROM; pass no left_basis")
        basis, left = _rom_bases(rom)
        if isinstance(rom, LinearROM):
            return cls(rom.Ad, rom.Bd, rom.Cr, basis, left_basis=left, **settings)
        mon = cls.__new__(cls)
        mon._configure(**settings)
        mon._set_nonlinear_rom(rom, basis, left, n_inputs)
        return mon

    def _configure(
        self,
        *,
        window: int = 50,
        overlap: float = 0.8,
        u_max: np.ndarray | None = None,
        u_min: np.ndarray | None = None,
        saturation_frac: float = 0.95,
        W_y: np.ndarray | None = None,
        snapshot_noise: float = 0.0,
        rank_rtol: float = 1e-2,
        rel_floor: float = 0.1,
        abs_floor: float = 1e-12,
        rcond: float = 1e-2,
        excitation_tol: float = 3e-2,
        stride: int = 1,
    ) -> None:
        """Validate and store the settings (the constructor's keyword arguments)."""
        if isinstance(stride, bool) or int(stride) != stride or stride < 1:
            raise ValueError(f"stride must be an integer ≥ 1, got {stride!r}")
        if window < 3:
            raise ValueError(f"window must be ≥ 3, got {window}")
        if not 0.0 <= overlap < 1.0:
            raise ValueError(f"overlap must lie in [0, 1), got {overlap}")
        if not 1e-6 <= rank_rtol < 1.0:
            raise ValueError(f"rank_rtol must lie in [1e-6, 1), got {rank_rtol}")
        if snapshot_noise < 0 or rel_floor < 0 or abs_floor < 0:
            raise ValueError("snapshot_noise, rel_floor and abs_floor must be non-negative")
        self.window = int(window)
        self._stride = int(stride)
        self.hop = window_hop(window, overlap)
        self._n_pred = windows_per_length(window, overlap)
        self._sat_frac = float(saturation_frac)
        self._snapshot_noise = float(snapshot_noise)
        self._rank_rtol = float(rank_rtol)
        self._rel_floor = float(rel_floor)
        self._abs_floor = float(abs_floor)
        self._error_scale = 0.0
        self._rcond = float(rcond)
        self._lsq_key, self._lsq_lwork = (0, 0, 0), (0, 0)  # ρ̂ fit's LAPACK workspace, per shape
        self._excitation_tol = float(excitation_tol)
        self._W_y = None if W_y is None else (np.diag(W_y) if np.ndim(W_y) == 1 else _mat(W_y, "W_y"))
        self.set_input_limits(u_min, u_max)

    @property
    def stride(self) -> int:
        """M: control steps per sample (a window spans window·stride control steps)."""
        return self._stride

    def set_error_scale(self, scale: float) -> None:
        """A floor on the normalizer of ē_w: ‖W_y(y − y_ref)‖ / max(‖W_y y_ref‖, rel_floor·max‖W_y y_ref‖,
        scale). For a regulation loop (y_ref ≡ 0) ē_w is otherwise undefined; with its healthy RMS
        output as ``scale`` it reads the output level relative to healthy operation. O(1)."""
        if not (math.isfinite(scale) and scale >= 0.0):
            raise ValueError(f"error scale must be finite and ≥ 0, got {scale}")
        self._error_scale = float(scale)

    def set_input_limits(self, u_min: np.ndarray | None, u_max: np.ndarray | None) -> None:
        """Actuator limits the saturation index s̄_w counts against (the limits in force: a cut
        of the actuator authority is reported by the actuators). u_min defaults to −u_max. O(m)."""
        self._u_max = None if u_max is None else np.asarray(u_max, dtype=float).ravel()
        self._u_min = None
        self._sat_hi = self._sat_lo = None
        if self._u_max is not None:
            self._u_min = -self._u_max if u_min is None else np.asarray(u_min, dtype=float).ravel()
            # u_i saturated ⇔ u_i > hi_i or u_i < lo_i; a limit of the wrong sign never counts
            f = self._sat_frac
            self._sat_hi = np.where(self._u_max > 0, f * self._u_max, np.inf)
            self._sat_lo = np.where(self._u_min < 0, f * self._u_min, -np.inf)

    # ------------------------------------------------------------------ configuration
    def set_rom(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Cr: np.ndarray,
        basis: np.ndarray | None = None,
        *,
        left_basis: np.ndarray | None = None,
    ) -> None:
        """Install a (new) ROM, e.g. after enrichment or an RLS update, and clear all buffers.

        Cost: O(N r²) for the orthonormality check / re-orthonormalization of Φ.
        """
        A, B, C = _mat(Ad, "Ad"), _mat(Bd, "Bd"), _mat(Cr, "Cr")
        r = A.shape[0]
        if A.shape != (r, r) or B.shape[0] != r or C.shape[1] != r:
            raise ValueError(f"inconsistent ROM shapes Ad {A.shape}, Bd {B.shape}, Cr {C.shape}")
        if self._u_max is not None and self._u_max.size != B.shape[1]:
            raise ValueError(f"u_max has {self._u_max.size} entries, ROM has m = {B.shape[1]}")
        self._Ad, self._Bd, self._Cr = A, np.ascontiguousarray(B), C
        self._rom_step = self._rom_output = None  # the linear predictions
        self.r, self.m, self.p = r, B.shape[1], C.shape[0]
        # predictions are rows r̂_jᵀ: [r̂_jᵀ A_dᵀ, r̂_jᵀ C_rᵀ] = r̂_jᵀ [A_dᵀ C_rᵀ] in one product
        self._prop = np.ascontiguousarray(np.hstack([A.T, C.T]))
        self._set_basis(basis, left_basis)

    def set_reduced_model(self, rom: Any, *, n_inputs: int | None = None) -> None:
        """Install any ROM (:class:`~aurora_flow.contracts.ReducedModel`) and clear all buffers,
        as :meth:`for_rom` builds the monitor: a :class:`~aurora_flow.contracts.LinearROM` is
        :meth:`set_rom` with its (Ad, Bd, Cr, Φ) and Ψ; any other ROM drives the ρ̄_w
        predictions by ``rom.step`` / ``rom.output``.

        Ψ: None (Ψ = Φ) when ``rom.left_basis is rom.basis``, else ``rom.left_basis``; a
        non-orthonormal Φ without a separate Ψ gets Ψ = Φ (its r = Φᵀx, a projection the monitor
        then uses as given). m of a nonlinear ROM: ``n_inputs``, else the size of ``u_max``, else
        the columns of the ROM's ``Bd``, ``Br`` or ``B``. Cost: O(N r²) (basis checks) plus one
        probe call of ``step`` and ``output`` (their shapes).
        """
        basis, left = _rom_bases(rom)
        if isinstance(rom, LinearROM):
            self.set_rom(rom.Ad, rom.Bd, rom.Cr, basis, left_basis=left)
        else:
            self._set_nonlinear_rom(rom, basis, left, n_inputs)

    def _set_nonlinear_rom(self, rom: Any, basis: np.ndarray | None, left_basis: np.ndarray | None,
                           n_inputs: int | None) -> None:
        name = type(rom).__name__
        step, output = getattr(rom, "step", None), getattr(rom, "output", None)
        if not (callable(step) and callable(output)):
            raise TypeError(f"{name} has no step(r, u) and output(r): the ROM residual ρ̄_w needs "
                            "its one-step map and output map")
        r = getattr(rom, "order", None)
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
            raise ValueError(f"{name}.order must be an integer ≥ 1, got {r!r}")
        r = int(r)
        if n_inputs is None and self._u_max is not None:
            n_inputs = self._u_max.size
        if n_inputs is None:
            for attr in ("Bd", "Br", "B"):
                Bm = getattr(rom, attr, None)
                if isinstance(Bm, np.ndarray) and Bm.ndim == 2 and Bm.shape[0] == r:
                    n_inputs = Bm.shape[1]
                    break
            else:
                raise ValueError(f"cannot tell the number of inputs of {name}: pass n_inputs or u_max")
        if isinstance(n_inputs, bool) or int(n_inputs) != n_inputs or n_inputs < 0:
            raise ValueError(f"n_inputs must be an integer ≥ 0, got {n_inputs!r}")
        m = int(n_inputs)
        if self._u_max is not None and self._u_max.size != m:
            raise ValueError(f"u_max has {self._u_max.size} entries, ROM has m = {m}")
        y0 = np.asarray(output(np.zeros(r)), dtype=float)
        r1 = np.asarray(step(np.zeros(r), np.zeros(m)), dtype=float)
        if y0.ndim != 1:
            raise ValueError(f"{name}.output(r) must return a 1-D (p,) array, got shape {y0.shape}")
        if r1.shape != (r,):
            raise ValueError(f"{name}.step(r, u) must return shape ({r},), got {r1.shape}")
        self._Ad = self._Bd = self._Cr = self._prop = None
        self._rom_step, self._rom_output = step, output
        self.r, self.m, self.p = r, m, y0.size
        self._set_basis(basis, left_basis)

    def _set_basis(self, basis: np.ndarray | None, left_basis: np.ndarray | None) -> None:
        r = self.r
        self._Q = self._Psi = None
        self.N: int | None = None
        if basis is not None:
            Phi = _mat(basis, "basis")
            if Phi.shape[1] != r:
                raise ValueError(f"basis has {Phi.shape[1]} columns, ROM order is {r}")
            orthonormal = np.max(np.abs(Phi.T @ Phi - np.eye(r))) <= _ORTHONORMALITY_TOL
            if left_basis is None and not orthonormal:
                raise ValueError("basis is not orthonormal: pass left_basis Ψ (r = Ψᵀx)")
            self._Q = Phi if orthonormal else np.linalg.qr(Phi)[0]
            self._Psi = Phi if left_basis is None else _mat(left_basis, "left_basis")
            if self._Psi.shape != Phi.shape:
                raise ValueError(f"left_basis shape {self._Psi.shape} differs from basis {Phi.shape}")
            self._same_psi = left_basis is None
            self.N = Phi.shape[0]
        self._Qa = self._Q
        self.reset()

    def set_healthy_snapshots(self, X: np.ndarray) -> int:
        """Add the directions healthy-operation snapshots X (N×K) occupy outside span(Φ) to the
        reference subspace of θ_prin (module docstring) and return how many were added:
        :func:`~aurora_flow.algorithms.subspace.directions_outside` with ``snapshot_noise`` and
        ``rank_rtol`` (the out-of-span part's singular directions above the noise-aware rank
        threshold relative to σ₁(X)). A new ROM (:meth:`set_rom`) clears them.
        Cost O(N K min(N, K)).
        """
        if self._Q is None:
            raise ValueError("healthy snapshots need a basis (the monitor was built without one)")
        Xh = _mat(X, "healthy snapshots")
        if Xh.shape[0] != self.N:
            raise ValueError(f"healthy snapshots have {Xh.shape[0]} rows, the basis has N = {self.N}")
        extra = directions_outside(Xh, self._Q, noise_level=self._snapshot_noise, rtol=self._rank_rtol)
        self._Qa = np.hstack([self._Q, extra]) if extra.shape[1] else self._Q
        self._stack_snapshot_block(keep_ring=True)
        if self._n:  # at least one block sample taken
            self._QX = self._X @ self._Qa
        else:
            self._QX = np.zeros((self.window, self._Qa.shape[1]))
        return self._Qa.shape[1] - self.r

    def _stack_snapshot_block(self, *, keep_ring: bool) -> None:
        """(Re)build the contiguous block [X; Q_aᵀ; Ψᵀ] ((W + r_a [+ r])×N) whose product with a
        snapshot gives its Gram row and projections in one GEMV; keep_ring keeps the ring X."""
        ra, W = self._Qa.shape[1], self.window
        rows = ra if self._same_psi else ra + self.r
        block = np.empty((W + rows, self.N))
        block[:W] = self._X if keep_ring else 0.0
        block[W : W + ra] = self._Qa.T
        if not self._same_psi:
            block[W + ra :] = self._Psi.T
        self._block = block
        self._X = block[:W]  # the ring buffer: a view, rows contiguous
        self._block_out = np.empty(W + rows)

    def reset(self) -> None:
        """Forget all samples (the next window closes W·stride steps from now). Cost O(N W)."""
        W, r, p = self.window, self.r, self.p
        self._n = 0  # control steps since reset; block b = n // stride
        self._n_windows = 0
        # per-block ring (slot b % W): sums/counts of the per-step ē and s̄ terms of complete
        # blocks, the block's sample (r, y_ref) and whether y_ref changed at a step in
        # (b M, (b+1) M]
        self._e_sum = np.zeros(W)
        self._e_cnt = np.zeros(W, dtype=np.intp)
        self._sat = np.zeros((W, self.m), dtype=bool)  # channel saturated at some step of the block
        self._R = np.zeros((W, r))
        self._Yr = np.zeros((W, p))
        self._chg = np.zeros(W, dtype=bool)
        self._yr_prev = np.zeros(p)
        self._yr_prev_b = b""  # bytes of _yr_prev; b"" until the first step
        self._neq = np.empty(p, dtype=bool)
        # sums of the current block (written to the rings at its last step)
        self._blk_e, self._blk_ne, self._blk_chg = 0.0, 0, False
        self._blk_sat = np.zeros(self.m, dtype=bool)
        self._sat_tmp = np.empty(self.m, dtype=bool)
        self._r_scale = 0.0
        self._has_x = np.zeros(W, dtype=bool)
        self._pred = np.zeros((self._n_pred, r))  # row j: prediction j
        self._pred_start = np.full(self._n_pred, -1)
        self._pred_dead = np.zeros(self._n_pred, dtype=bool)  # nonlinear ROM: prediction left ℝ^r
        self._pred_sum = np.zeros(self._n_pred)
        self._n_scored = 0  # scored steps since reset; prediction j counts n_scored − its start value
        self._pred_cnt0 = np.zeros(self._n_pred, dtype=int)
        self._ref_scale = 0.0
        self._y_scale = 0.0
        # per-step scratch: [A_d r̂_j, C_r r̂_j] rows, residuals, ratios, B_d u, y − y_ref
        self._prod = np.empty((self._n_pred, r + p))
        self._prod_next, self._prod_out = self._prod[:, :r], self._prod[:, r:]
        self._res = np.empty((self._n_pred, p))
        self._ratio = np.empty(self._n_pred)
        self._bu = np.empty(r)
        self._d = np.empty(p)
        self._d_pred = np.empty(p)
        if self.N is not None:
            self._stack_snapshot_block(keep_ring=False)
            self._G = np.zeros((W, W))
            self._QX = np.zeros((W, self._Qa.shape[1]))

    # ------------------------------------------------------------------ per step
    def update(
        self,
        k: int,
        x: np.ndarray | None,
        y_meas: np.ndarray,
        u: np.ndarray,
        y_ref: np.ndarray,
        r_hat: np.ndarray | None = None,
        u_model: np.ndarray | None = None,
    ) -> WindowMetrics | None:
        """Feed control step k (consecutive calls); returns the metrics when a window closes
        (at the last step of a window's last block).

        Args:
            k: global step index (reported in the metrics).
            x: (N,) full-state snapshot x_k or None (used at the first step of a block only).
            y_meas: (p,) measured output y_k; u: (m,) applied input u_k; y_ref: (p,) reference.
            r_hat: (r,) controller state estimate r̂_k, or None (then Ψᵀ x_k is used); used at
                the first step of a block only.
            u_model: (m,) input that drives the ρ̄_w predictions, e.g. u_k plus a measured
                disturbance entering through B; default u_k. s̄_w always counts u_k.

        Cost per step: O(r² + p r) with 5 concurrent window predictions (a nonlinear ROM: one
        ``step`` and one ``output`` call per started prediction, ≤ 5), plus O(N (W + r)) at
        the first step of a block when a snapshot is given; at a window boundary
        O(W r² + r³) (ρ̂_w) and O(W³ + W r²) (rank, angle).
        """
        W, n, r, M = self.window, self._n, self.r, self._stride
        b, t = divmod(n, M)  # block, step within the block
        slot = b % W
        y = np.asarray(y_meas, dtype=float).ravel()
        uu = np.asarray(u, dtype=float).ravel()
        yr = np.asarray(y_ref, dtype=float).ravel()

        # set-point change at the transition n−1 → n; it belongs to block (n − 1) // M. Equal
        # bytes settle the common case (~50 ns instead of ~2 µs for a ufunc and any()); the
        # float comparison decides otherwise (±0 are equal, as in `!=`; a NaN set point repeated
        # bit for bit counts as unchanged)
        if t == 0:
            self._blk_e, self._blk_ne, self._blk_chg = 0.0, 0, False
            self._blk_sat[:] = False
        yr_b = yr.tobytes()
        if yr_b != self._yr_prev_b:
            if n > 0 and np.not_equal(yr, self._yr_prev, out=self._neq).any():
                if t == 0:
                    self._chg[(slot - 1) % W] = True
                else:
                    self._blk_chg = True
            self._yr_prev[:] = yr
            self._yr_prev_b = yr_b

        # tracking error term
        if self._W_y is None:
            d, ref = np.subtract(y, yr, out=self._d), yr
        else:
            d, ref = self._W_y @ (y - yr), self._W_y @ yr
        ref_n = math.sqrt(float(ref @ ref))
        if ref_n > self._ref_scale:
            self._ref_scale = ref_n
        if self._ref_scale > self._abs_floor or self._error_scale > 0.0:
            e = math.sqrt(float(d @ d)) / max(ref_n, self._rel_floor * self._ref_scale, self._error_scale)
            if math.isfinite(e):
                self._blk_e += e
                self._blk_ne += 1

        # saturation term
        if self._sat_hi is not None:
            np.logical_or(self._blk_sat, np.greater(uu, self._sat_hi, out=self._sat_tmp), out=self._blk_sat)
            np.logical_or(self._blk_sat, np.less(uu, self._sat_lo, out=self._sat_tmp), out=self._blk_sat)

        r_proj = None
        if t == 0:
            # block sample. Snapshot: ring buffer row, then Gram row and projections in one GEMV
            if x is not None and self.N is not None:
                row = self._X[slot]
                row[:] = np.asarray(x, dtype=float).ravel()
                out = np.dot(self._block, row, out=self._block_out)
                g, ra = out[:W], self._QX.shape[1]
                self._G[slot, :] = g
                self._G[:, slot] = g
                self._QX[slot] = out[W : W + ra]
                self._has_x[slot] = True
                r_proj = out[W : W + r] if self._same_psi else out[W + ra :]
            else:
                self._has_x[slot] = False
            if r_hat is not None:
                self._R[slot] = np.asarray(r_hat, dtype=float).ravel()
            elif r_proj is not None:
                self._R[slot] = r_proj
            else:
                self._R[slot] = np.nan
            if r_hat is not None or r_proj is not None:
                rv = self._R[slot]
                r_n = math.sqrt(float(rv @ rv))
                if r_n > self._r_scale:
                    self._r_scale = r_n
            self._Yr[slot] = yr

            # window predictions: start one every hop blocks (at the block's first step)
            if b % self.hop == 0:
                j = (b // self.hop) % self._n_pred
                anchor = r_proj if r_proj is not None else (None if r_hat is None else self._R[slot])
                self._pred[j] = 0.0 if anchor is None else anchor
                self._pred_start[j] = n if anchor is not None else -1
                self._pred_sum[j] = 0.0
                self._pred_cnt0[j] = self._n_scored
                self._pred_dead[j] = False

        # score and propagate every step. Rows of inactive predictions (start −1) are scored and
        # propagated too; their sums are never read.
        y_n = math.sqrt(float(y @ y))
        if y_n > self._y_scale:
            self._y_scale = y_n
        um = uu if u_model is None else np.asarray(u_model, dtype=float).ravel()
        if self._rom_step is not None:
            self._predict_nonlinear(y, y_n, um)
        else:
            np.dot(self._pred, self._prop, out=self._prod)  # rows [A_d r̂_j, C_r r̂_j]
            if self._y_scale > self._abs_floor:
                res = np.subtract(self._prod_out, y, out=self._res)
                ratio = np.vecdot(res, res, out=self._ratio)
                np.sqrt(ratio, out=ratio)
                np.divide(ratio, max(y_n, self._rel_floor * self._y_scale), out=ratio)
                np.add(self._pred_sum, ratio, out=self._pred_sum)
                self._n_scored += 1
            np.add(self._prod_next, np.dot(self._Bd, um, out=self._bu), out=self._pred)

        self._n = n + 1
        if t != M - 1:
            return None
        # block complete: its sums and flag into the ring
        self._e_sum[slot], self._e_cnt[slot] = self._blk_e, self._blk_ne
        self._sat[slot] = self._blk_sat
        self._chg[slot] = self._blk_chg
        if b + 1 < W or (b + 1 - W) % self.hop != 0:
            return None
        j_done = ((b + 1 - W) // self.hop) % self._n_pred
        rho_bar, cnt = np.nan, self._n_scored - int(self._pred_cnt0[j_done])
        if self._pred_start[j_done] == n + 1 - W * M and cnt > 0:
            rho_bar = float(self._pred_sum[j_done] / cnt)
        self._pred_start[j_done] = -1
        self._pred[j_done] = 0.0
        metrics = self._close_window(k, rho_bar)
        self._n_windows += 1
        return metrics

    def _predict_nonlinear(self, y: np.ndarray, y_n: float, um: np.ndarray) -> None:
        """Score ŷ_j = output(r̂_j) against y_k and advance r̂_j ← step(r̂_j, u_k) for each
        started prediction j (module docstring, "ROMs"). A prediction whose output or residual
        is no longer finite (the ROM diverged from its anchor) scores +∞ from then on and is no
        longer stepped. Cost: one ``output`` and one ``step`` call per started prediction."""
        scored = self._y_scale > self._abs_floor
        den = max(y_n, self._rel_floor * self._y_scale)
        pred, start, dead, sums = self._pred, self._pred_start, self._pred_dead, self._pred_sum
        step, output = self._rom_step, self._rom_output
        with np.errstate(over="ignore", invalid="ignore"):
            for j in range(self._n_pred):
                if start[j] < 0:
                    continue
                if dead[j]:
                    if scored:
                        sums[j] = math.inf
                    continue
                rj = pred[j]
                if scored:
                    d = np.subtract(output(rj), y, out=self._d_pred)
                    ratio = math.sqrt(float(d @ d)) / den
                    if not math.isfinite(ratio):
                        dead[j], sums[j] = True, math.inf
                        continue
                    sums[j] += ratio
                pred[j] = step(rj, um)
        if scored:
            self._n_scored += 1

    # ------------------------------------------------------------------ window boundary
    def _close_window(self, k: int, rho_bar: float) -> WindowMetrics:
        W = self.window
        s0 = (self._n // self._stride) % W  # slot of the oldest block
        n_e = int(self._e_cnt.sum())
        e_bar = float(np.add.reduce(self._e_sum[self._e_cnt > 0]) / n_e) if n_e else np.nan
        s_bar = float(np.count_nonzero(self._sat.any(axis=0)) / self.m) if self.m else 0.0
        rank = theta = None
        if self.N is not None and np.all(self._has_x):
            rank, theta = self._rank_and_angle()
        R = np.concatenate((self._R[s0:], self._R[:s0]))  # chronological: oldest first
        Yr = np.concatenate((self._Yr[s0:], self._Yr[:s0]))
        chg = np.concatenate((self._chg[s0:], self._chg[:s0]))
        return WindowMetrics(
            index=self._n_windows, step=int(k), order=self.r, e_bar=e_bar, rho_bar=rho_bar,
            s_bar=s_bar, rho_hat=self._closed_loop_radius(R, Yr, chg), rank=rank, theta_max=theta,
        )

    def _closed_loop_radius(self, R: np.ndarray, Yr: np.ndarray, chg: np.ndarray) -> float:
        """ρ(M̂)^{1/(L M)} from the min-norm LS fit of
        (R₊L − r̄₊L) ≈ [M̂ B̂] [(R − r̄); (Y_ref − ȳ_ref)] over the window's W block samples (lag L
        samples, stride M, module docstring); chg[j]: y_ref changed at a control step between
        samples j and j + 1.

        NaN when the window is not informative: the centred motion is below
        ``excitation_tol`` times the largest ‖r_k‖ seen (a quasi-static window, e.g. a slow
        drift of the set point, makes any growth rate fit). Cost O(W (r + p)² + r³).
        """
        if not np.isfinite(R).all():
            return np.nan
        W, r, p = R.shape[0], self.r, Yr.shape[1]
        L = max(1, min(self.hop, W // 5))
        if not chg[:-1].any():  # the common case: every pair steady
            n_pairs = W - L
            R0, R1, Yc = R[:-L], R[L:], Yr[:-L]
        else:  # pair i is steady iff no set-point change between samples i and i+L (flags i..i+L−1)
            n_change = np.zeros(W, dtype=np.intp)
            np.cumsum(chg[:-1], out=n_change[1:])
            steady = n_change[L:] == n_change[:-L]
            n_pairs = int(np.count_nonzero(steady))
            R0, R1, Yc = R[:-L][steady], R[L:][steady], Yr[:-L][steady]
        if n_pairs < r + p + 2:
            return np.nan
        R0 = R0 - _mean0(R0)
        R1 = R1 - _mean0(R1)
        motion = math.sqrt(float(np.vdot(R0, R0)) / n_pairs)
        if not motion > self._excitation_tol * self._r_scale:
            return np.nan
        # dominant directions of the window's motion, few enough for a 3× overdetermined fit
        if self._rcond >= _GRAM_RCOND_MIN:  # σ², V from the r×r Gram matrix: 2-3× cheaper
            lam, V, info = lapack.dsyev(R0.T @ R0, compute_v=1, lower=1)
            sv, V = np.sqrt(np.clip(lam[::-1], 0.0, None)), V[:, ::-1]
        else:
            _, sv, Vt, info = lapack.dgesdd(R0, compute_uv=1, full_matrices=0)
            V = Vt.T
        _lapack_ok(info, "decomposition of the window motion")
        k = min(int(np.count_nonzero(sv > self._rcond * sv[0])), max(1, (n_pairs - p - 1) // 3))
        V = V[:, :k]
        X0 = np.concatenate((R0 @ V, Yc - _mean0(Yc)), axis=1)
        Mt = self._min_norm_fit(X0, R1 @ V)
        wr, wi, _, _, info = lapack.dgeev(Mt[:k], compute_vl=0, compute_vr=0)
        _lapack_ok(info, "eigenvalues of the closed-loop map")
        return float(np.max(np.hypot(wr, wi)) ** (1.0 / (L * self._stride)))

    def _min_norm_fit(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """The minimum-norm least-squares solution of X M = Y with singular values of X at or
        below ``rcond``·σ₁ treated as zero (LAPACK ``dgelsd``'s rule). For rcond ≥
        ``_GRAM_RCOND_MIN`` through λ(XᵀX) (σ_i² > rcond² σ₁²: the kept part of X has κ ≤ 1/rcond,
        so the squared condition number costs nothing that matters), 2-3× cheaper than the SVD."""
        if self._rcond >= _GRAM_RCOND_MIN:
            lam, Q, info = lapack.dsyev(X.T @ X, compute_v=1, lower=1)
            _lapack_ok(info, "least-squares fit of the closed-loop map")
            keep = lam > self._rcond**2 * lam[-1]
            Q = Q[:, keep]
            return (Q / lam[keep]) @ (Q.T @ (X.T @ Y))
        n, k, q = X.shape[0], X.shape[1], Y.shape[1]
        if (n, k, q) != self._lsq_key:
            lwork, liwork, info = lapack.dgelsd_lwork(n, k, q, cond=self._rcond)
            _lapack_ok(info, "least-squares workspace query")
            self._lsq_key, self._lsq_lwork = (n, k, q), (int(lwork), int(liwork))
        M, _, _, info = lapack.dgelsd(X, Y, *self._lsq_lwork, cond=self._rcond)
        _lapack_ok(info, "least-squares fit of the closed-loop map")
        return M

    def _rank_and_angle(self) -> tuple[int, float]:
        """Noise-aware rank of X (W×N ring) from λ(G), and the largest principal angle between
        span(Φ) and the rank-k dominant left singular subspace of X. O(W³ + W r²)."""
        lam, V, info = lapack.dsyevd(self._G, compute_v=1, lower=1)
        _lapack_ok(info, "eigendecomposition of the snapshot Gram matrix")
        lam, V = lam[::-1], V[:, ::-1]
        sig = np.sqrt(np.clip(lam, 0.0, None))
        if sig[0] == 0.0:
            return 0, 0.0
        thr = rank_threshold((self.N, self.window), sig[0], noise_level=self._snapshot_noise,
                             rtol=self._rank_rtol)
        kk = int(np.sum(sig > thr))
        if kk == 0:
            return 0, 0.0
        if self.r == 0:
            return kk, math.pi / 2
        # min(r, k) principal angles, as scipy.linalg.subspace_angles(Φ, U_k); largest first
        _, cosines, _, info = lapack.dgesdd((self._QX.T @ V[:, :kk]) / sig[:kk], compute_uv=0)
        _lapack_ok(info, "SVD of the projected singular vectors")
        return kk, float(np.arccos(np.clip(cosines.min(), 0.0, 1.0)))
