"""Property-based checks (hypothesis) of the Definition-1 classifier and the window monitor.

The expected behaviour is computed here, independently of the library, from the paper's rule
and its default thresholds (ρ_lo = 0.05, ρ_hi = 0.15, θ_thr = 15°, e_hi = 0.10, rank margin
max(2, ⌈0.2 r⌉), C2 rank ≤ r + 1, s̄ > 0.3), with the persistence counts read from the
thresholds under test (drawn around the paper's 3 / 3 / 2 / 5):

P1  Proposition 1 (partition): on a degraded window (ē_w > τ) the C1, C2 and C3 conditions are
    mutually exclusive; a decisive C1/C2/C3 diagnosis meets its category's conditions (zone and
    evidence) on the window it is issued on; outside the indeterminate zone (ρ̄ < ρ_lo or
    ρ̄ > ρ_hi) a degraded window is never labelled — nor made a candidate — with a category of
    the other zone; inside it (or ρ̄ NaN) it is indeterminate or escalates; a healthy window is
    'none'. The library's evidence rules agree with the paper's conditions, and C1 and C2
    evidence never hold together.
P2  Persistence: C1 (C3) is issued exactly when the last c1_windows (c3_windows) consecutive
    windows since the last decisive diagnosis were degraded with its evidence; C2 exactly when
    the window has C2 evidence and ρ̄ rose strictly over the last c2_windows windows since the
    last decisive diagnosis; 'escalate' exactly on the (limit + 1)-th consecutive indeterminate
    window; instability exactly on the 2nd consecutive window with ρ̂_w > 1.02 (a separate
    property, the other sequences keep ρ̂_w < 1).
P3  Stride invariance of the monitor (its docstring: 'A window spans W·M control steps ...
    buffers and window work stay sized by W; ē_w, s̄_w and ρ̄_w still use every step', samples
    are taken at each block's first step, ρ̂_w = ρ(M̂)^{1/(L M)}):
      - a stride-M monitor of window W closes its windows at the same steps and reports the
        same ē_w, s̄_w, ρ̄_w as a stride-1 monitor of window W·M (same overlap, hop·M steps) fed
        the same control steps;
      - its rank, θ_prin and ρ̂_w^M equal those of a stride-1 monitor of window W fed the
        subsampled sequence (every M-th step, the block samples), whatever the snapshots and
        estimates in between, provided the set point changes on the block grid only;
      - when y, u and y_ref are held over each block (zero-order hold of the subsampled
        sequence), ē_w and s̄_w equal the subsampled monitor's too; in any case s̄_w is at
        least the subsampled monitor's (its samples are steps of the window).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aurora_flow.supervision import DegradationClassifier, SupervisorThresholds, WindowMetrics, WindowMonitor
from aurora_flow.supervision.categories import CATEGORIES

# the paper's Definition-1 defaults (the thresholds under test keep them)
RHO_LO, RHO_HI, E_HI, SAT, INSTABILITY = 0.05, 0.15, 0.10, 0.3, 1.02
THETA_THR = math.radians(15.0)
NAN = math.nan
DECISIVE = {"C1", "C2", "C3", "escalate", "instability"}
OUTCOMES = {"none", "pending", "indeterminate"} | DECISIVE

RULE_SETTINGS = settings(max_examples=200, deadline=None, derandomize=True,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
MONITOR_SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                            suppress_health_check=[HealthCheck.too_slow])


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


def _down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def _margin(r: int) -> int:
    """max(2, ⌈0.2 r⌉) in integer arithmetic."""
    return max(2, -(-r // 5))


# ---------------------------------------------------------------------- the paper's conditions


def _degraded(m: WindowMetrics, tau: float) -> bool:
    return m.e_bar > tau  # NaN: no usable tracking error, not degraded


def _zone(m: WindowMetrics) -> str | None:
    if m.rho_bar > RHO_HI:
        return "rom_inadequate"
    if m.rho_bar < RHO_LO:
        return "rom_accurate"
    return None  # ρ_lo ≤ ρ̄ ≤ ρ_hi or NaN: indeterminate zone


def _c1_evidence(m: WindowMetrics) -> bool:
    return m.rank is not None and m.theta_max is not None and (
        m.rank >= m.order + _margin(m.order) or m.theta_max > THETA_THR)


def _c2_evidence(m: WindowMetrics) -> bool:
    return m.rank is not None and m.theta_max is not None and (
        m.rank <= m.order + 1 and m.theta_max <= THETA_THR)


def _c3_evidence(m: WindowMetrics, margins_ok: bool | None) -> bool:
    return m.e_bar > E_HI and (m.s_bar > SAT or margins_ok is False)


def _conditions(m: WindowMetrics, tau: float, margins_ok: bool | None) -> dict[str, bool]:
    """Definition 1's three (window-wise) conditions, each evaluated on its own."""
    deg = _degraded(m, tau)
    return {
        "C1": deg and m.rho_bar > RHO_HI and _c1_evidence(m),
        "C2": deg and m.rho_bar > RHO_HI and _c2_evidence(m),
        "C3": deg and m.rho_bar < RHO_LO and _c3_evidence(m, margins_ok),
    }


def _indeterminate(m: WindowMetrics, tau: float, margins_ok: bool | None) -> bool:
    """Degraded and no category's evidence: residual in the band / NaN, ROM inadequate without
    subspace verdict, or ROM accurate with ē > e_hi and no cause (ē ≤ e_hi is 'pending')."""
    if not _degraded(m, tau) or any(_conditions(m, tau, margins_ok).values()):
        return False
    return not (m.rho_bar < RHO_LO and m.e_bar <= E_HI)


# ---------------------------------------------------------------------- strategies


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


RHO_HIGH = st.sampled_from([_up(RHO_HI), 0.3]) | _floats(_up(RHO_HI), 0.6)
RHO_LOW = st.sampled_from([_down(RHO_LO), 0.0, 0.01]) | _floats(0.0, _down(RHO_LO))
RHO_BAND = st.sampled_from([RHO_LO, RHO_HI, 0.1, NAN]) | _floats(RHO_LO, RHO_HI)
RHO_ANY = st.sampled_from([RHO_LO, RHO_HI, _down(RHO_LO), _up(RHO_HI), NAN]) | _floats(0.0, 0.6)
THETA_SMALL = st.sampled_from([0.0, THETA_THR, _down(THETA_THR)]) | _floats(0.0, THETA_THR)
THETA_LARGE = st.sampled_from([_up(THETA_THR), math.radians(40.0)]) | _floats(_up(THETA_THR), math.pi / 2)
THETA_ANY = THETA_SMALL | THETA_LARGE
S_ANY = st.sampled_from([0.0, SAT, _up(SAT), 0.5, 1.0]) | _floats(0.0, 1.0)
S_HIGH = st.sampled_from([_up(SAT), 0.5, 1.0]) | _floats(_up(SAT), 1.0)
S_LOW = st.sampled_from([0.0, SAT]) | _floats(0.0, SAT)
MARGINS = st.sampled_from([None, True, False])
KINDS = ["random", "healthy", "c1", "c2", "c3", "below_e_hi", "band", "gap", "no_cause"]


@st.composite
def _thresholds(draw) -> SupervisorThresholds:
    return SupervisorThresholds(
        tau=draw(st.sampled_from([0.05, 0.02, 0.12])),
        c1_windows=draw(st.sampled_from([3, 1, 2, 4])),
        c2_windows=draw(st.sampled_from([3, 2, 4])),
        c3_windows=draw(st.sampled_from([2, 1, 3])),
        indeterminate_limit=draw(st.sampled_from([5, 0, 1, 2])),
    )


@st.composite
def _template(draw, t: SupervisorThresholds) -> dict:
    """One window's metrics, biased towards a kind of window (the kind is only a generation
    bias: the checks classify every window from its metrics)."""
    kind = draw(st.sampled_from(KINDS))
    tau = t.tau
    r = draw(st.integers(11, 30) if kind == "gap" else st.integers(1, 30))
    mg = _margin(r)
    degraded_e = st.sampled_from([_up(tau), _up(E_HI), 0.3]) | _floats(_up(tau), 0.6)
    w = dict(
        r=r,
        e=draw(st.sampled_from([tau, _up(tau), E_HI, _up(E_HI), 0.0, NAN]) | _floats(0.0, 0.6)),
        rho=draw(RHO_ANY),
        s=draw(S_ANY),
        rank=draw(st.sampled_from([r, r + 1, r + 2, r + mg - 1, r + mg, 0]) | st.integers(0, r + mg + 3)),
        theta=draw(THETA_ANY),
        margins_ok=draw(MARGINS),
    )
    if kind == "healthy":
        w["e"] = draw(st.sampled_from([tau, 0.0, NAN]) | _floats(0.0, tau))
    elif kind != "random":
        w["e"] = draw(degraded_e)
    if kind == "c1":
        w["rho"] = draw(RHO_HIGH)
        if draw(st.booleans()):
            w["rank"] = draw(st.integers(r + mg, r + mg + 3))
        else:
            w["theta"] = draw(THETA_LARGE)
    elif kind == "c2":
        w["rho"], w["rank"], w["theta"] = draw(RHO_HIGH), draw(st.integers(0, r + 1)), draw(THETA_SMALL)
    elif kind == "gap":
        w["rho"], w["rank"], w["theta"] = draw(RHO_HIGH), draw(st.integers(r + 2, r + mg - 1)), draw(THETA_SMALL)
    elif kind == "band":
        w["rho"] = draw(RHO_BAND)
    elif kind in ("c3", "below_e_hi", "no_cause"):
        w["rho"] = draw(RHO_LOW)
        if kind == "c3":
            w["e"] = draw(st.sampled_from([_up(E_HI), 0.3]) | _floats(_up(E_HI), 0.6))
            if draw(st.booleans()):
                w["s"] = draw(S_HIGH)
            else:
                w["margins_ok"] = False
        elif kind == "no_cause":
            w["e"] = draw(st.sampled_from([_up(E_HI), 0.3]) | _floats(_up(E_HI), 0.6))
            w["s"], w["margins_ok"] = draw(S_LOW), draw(st.sampled_from([None, True]))
        elif tau < E_HI:
            w["e"] = draw(st.sampled_from([_up(tau), E_HI]) | _floats(_up(tau), E_HI))
    if kind != "random" and not draw(st.integers(0, 5)):
        w["rank"] = w["theta"] = None  # no snapshots
    return w


@st.composite
def _scenario(draw, *, unstable: bool = False) -> tuple[SupervisorThresholds, list[tuple[WindowMetrics, bool | None]]]:
    """Thresholds and a sequence of windows made of runs of similar windows (so persistence,
    interruptions, strict rises and flat residuals occur), ρ̂_w < 1 unless ``unstable``."""
    t = draw(_thresholds())
    rho_hat = (st.sampled_from([INSTABILITY, _up(INSTABILITY), 1.05, 0.5, NAN]) | _floats(0.0, 1.2)
               if unstable else st.just(NAN) | _floats(0.0, 0.999))
    # a small palette of window templates, reused along the sequence: runs of one kind
    # interrupted by another (A A B A A A ...) are then common
    palette = draw(st.lists(_template(t), min_size=1, max_size=4))
    seq: list[tuple[WindowMetrics, bool | None]] = []
    for _ in range(draw(st.integers(1, 10))):
        w = palette[draw(st.integers(0, len(palette) - 1))]
        step = draw(st.sampled_from([0.0, 0.0, 0.01, -0.01, 0.03]))
        for k in range(draw(st.integers(1, 5))):
            i = len(seq)
            rho = w["rho"] + k * step if math.isfinite(w["rho"]) else w["rho"]
            m = WindowMetrics(i, 10 * i, w["r"], w["e"], max(rho, 0.0), w["s"], draw(rho_hat),
                              w["rank"], w["theta"])
            seq.append((m, w["margins_ok"]))
    return t, seq


def _classify(t: SupervisorThresholds, seq):
    clf = DegradationClassifier(t)
    return [clf.update(m, margins_ok=mo) for m, mo in seq]


# ---------------------------------------------------------------------- P1


@RULE_SETTINGS
@given(_scenario())
def test_p1_partition(scenario) -> None:
    t, seq = scenario
    diags = _classify(t, seq)
    assert len(diags) == len(seq)
    for (m, mo), d in zip(seq, diags):
        assert d.window == m.index and d.category in OUTCOMES  # one outcome per window
        cond = _conditions(m, t.tau, mo)
        assert sum(cond.values()) <= 1  # Proposition 1: exactly one category when decisive
        # the library's evidence rules are the paper's conditions; C1 and C2 exclude each other
        ev1 = CATEGORIES["C1"].evidence(m, t, mo) is not None
        ev2 = CATEGORIES["C2"].evidence(m, t, mo) is not None
        assert not (ev1 and ev2)
        assert ev1 == _c1_evidence(m) and ev2 == _c2_evidence(m)
        if not _degraded(m, t.tau):
            assert d.category == "none"
            continue
        if d.category in ("C1", "C2", "C3"):
            assert cond[d.category], (d.category, m, mo)
        labels = {d.category, d.evidence.get("candidate")}
        zone = _zone(m)
        if zone == "rom_inadequate":
            assert "C3" not in labels
        elif zone == "rom_accurate":
            assert not labels & {"C1", "C2"}
        else:
            assert d.category in ("indeterminate", "escalate")
            assert d.evidence["reason"] == "residual_in_indeterminate_zone"


# ---------------------------------------------------------------------- P2


def _run_length(flags: list[bool], i: int, after: int) -> int:
    """Consecutive True flags ending at i, counting windows with index > after only."""
    n = 0
    while i - n > after and flags[i - n]:
        n += 1
    return n


@RULE_SETTINGS
@given(_scenario())
def test_p2_persistence(scenario) -> None:
    t, seq = scenario
    diags = _classify(t, seq)
    conds = [_conditions(m, t.tau, mo) for m, mo in seq]
    c1 = [c["C1"] for c in conds]
    c3 = [c["C3"] for c in conds]
    indet = [_indeterminate(m, t.tau, mo) for m, mo in seq]
    rho = [m.rho_bar for m, _ in seq]
    last = -1  # index of the last decisive diagnosis (after it all counters restart)
    for i, d in enumerate(diags):
        cat = d.category
        # C1 after c1_windows consecutive C1 windows (the preceding c1_windows − 1 too), and then
        n1 = _run_length(c1, i, last)
        assert (cat == "C1") == (n1 >= t.c1_windows), (i, cat, n1)
        if cat == "C1":
            assert all(c1[j] for j in range(i - t.c1_windows + 1, i + 1))
        # C3 after c3_windows consecutive C3 windows
        n3 = _run_length(c3, i, last)
        assert (cat == "C3") == (n3 >= t.c3_windows), (i, cat, n3)
        if cat == "C3":
            assert all(c3[j] for j in range(i - t.c3_windows + 1, i + 1))
        # C2: C2 evidence now and ρ̄ strictly rising over the last c2_windows windows
        k = t.c2_windows
        rising = i - last >= k and all(rho[j] < rho[j + 1] for j in range(i - k + 1, i))
        assert (cat == "C2") == (conds[i]["C2"] and rising), (i, cat, rho[max(0, i - k + 1) : i + 1])
        # escalation on the (limit + 1)-th consecutive indeterminate window
        n_ind = _run_length(indet, i, last)
        assert (cat == "escalate") == (n_ind > t.indeterminate_limit), (i, cat, n_ind)
        if indet[i] and cat != "escalate":
            assert cat == "indeterminate"
        if _degraded(seq[i][0], t.tau) and not indet[i] and cat not in DECISIVE:
            assert cat == "pending"
        assert cat != "instability"  # ρ̂_w < 1 throughout
        if cat in DECISIVE:
            last = i


@RULE_SETTINGS
@given(_scenario(unstable=True))
def test_p2_instability_first(scenario) -> None:
    """'If ρ̂_w > 1.02 persists over two consecutive windows, the system reverts': instability
    exactly on the 2nd consecutive such window (counted afresh after each instability); while
    it is being confirmed a degraded window takes no other route; a decisive category is only
    issued on a window with ρ̂_w ≤ 1.02 and still meets its conditions."""
    t, seq = scenario
    diags = _classify(t, seq)
    unstable = [m.rho_hat > INSTABILITY for m, _ in seq]
    last = -1
    for i, ((m, mo), d) in enumerate(zip(seq, diags)):
        n = _run_length(unstable, i, last)
        assert (d.category == "instability") == (n >= t.instability_windows), (i, d.category, n)
        if d.category == "instability":
            last = i
        elif n > 0:
            assert d.category == ("pending" if _degraded(m, t.tau) else "none")
            if d.category == "pending":
                assert d.evidence["candidate"] == "instability"
        if d.category in ("C1", "C2", "C3"):
            assert not unstable[i] and _conditions(m, t.tau, mo)[d.category]
        if not _degraded(m, t.tau) and d.category != "instability":
            assert d.category == "none"


# ---------------------------------------------------------------------- P3


@MONITOR_SETTINGS
@given(seed=st.integers(0, 2**32 - 1), M=st.sampled_from([1, 2, 3, 4]),
       geometry=st.sampled_from([(10, 0.5), (10, 0.8), (20, 0.75), (12, 0.5), (10, 0.0)]),
       held=st.booleans())
def test_p3_monitor_statistics_are_stride_invariant(seed: int, M: int, geometry, held: bool) -> None:
    """The invariants of the module docstring's P3 on a random closed-loop-like run: a stable
    plant (N = 12) driven by random inputs, a random order-3 ROM with an orthonormal basis,
    set-point steps on the block grid, missing snapshots and estimates (at block starts and in
    between), saturating inputs; ``held``: y, u, y_ref constant over each block."""
    W, overlap = geometry
    rng = np.random.default_rng(seed)
    N, r, m, p = 12, 3, 2, 2
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    A = 0.9 * np.linalg.qr(rng.standard_normal((r, r)))[0]
    B, C = rng.standard_normal((r, m)), rng.standard_normal((p, r))
    Qp = np.linalg.qr(rng.standard_normal((N, N)))[0]
    Ap, Bp = Qp @ np.diag(rng.uniform(0.5, 0.97, N)) @ Qp.T, rng.standard_normal((N, m))
    Cp = C @ Phi.T + 0.1 * rng.standard_normal((p, N))
    kw = dict(window=W, overlap=overlap, u_max=np.ones(m))
    mon = WindowMonitor(A, B, C, Phi, stride=M, **kw)
    sub = WindowMonitor(A, B, C, Phi, **kw)
    big = WindowMonitor(A, B, C, Phi, **(kw | {"window": W * M}))
    hop = mon.hop
    assert sub.hop == hop and big.hop == hop * M  # W (1 − overlap) is an integer here
    n_blocks = W + 3 * hop + int(rng.integers(0, hop + 1))
    K = n_blocks * M + int(rng.integers(0, M))  # a trailing partial block closes nothing
    levels = rng.standard_normal((n_blocks // 7 + 2, p)) + 1.0
    x = rng.standard_normal(N)
    hold_u = hold_y = None
    mets = {"mon": [], "sub": [], "big": []}
    for k in range(K):
        b, first = divmod(k, M)[0], k % M == 0
        y_ref = levels[b // 7]  # changes only between blocks
        u = 1.3 * rng.standard_normal(m)
        y = Cp @ x + 0.01 * rng.standard_normal(p)
        if held:
            if first:
                hold_u, hold_y = u, y
            u, y = hold_u, hold_y
        snap = None if rng.random() < 0.05 else x.copy()
        est = None if rng.random() < 0.1 else Phi.T @ x + 0.01 * rng.standard_normal(r)
        for name, mo, kk in (("mon", mon, k), ("big", big, k)):
            out = mo.update(kk, snap, y, u, y_ref, est)
            if out is not None:
                mets[name].append(out)
        if first and b < K // M:
            out = sub.update(b, snap, y, u, y_ref, est)
            if out is not None:
                mets["sub"].append(out)
        x = Ap @ x + Bp @ u + 0.1 * rng.standard_normal(N)
    got, ref_sub, ref_big = mets["mon"], mets["sub"], mets["big"]
    assert len(got) == len(ref_sub) == len(ref_big) >= 3
    for a, s, g in zip(got, ref_sub, ref_big):
        assert a.index == s.index == g.index
        assert a.step == g.step == (s.step + 1) * M - 1
        # every-step statistics: those of the stride-1 monitor of window W·M
        assert a.s_bar == g.s_bar
        np.testing.assert_allclose(a.e_bar, g.e_bar, rtol=1e-12)
        np.testing.assert_allclose(a.rho_bar, g.rho_bar, rtol=1e-12)
        # sample statistics: those of the stride-1 monitor of the subsampled run
        assert a.rank == s.rank and (a.theta_max is None) == (s.theta_max is None)
        if a.theta_max is not None:
            assert abs(a.theta_max - s.theta_max) <= 1e-12
        assert math.isnan(a.rho_hat) == math.isnan(s.rho_hat)
        if not math.isnan(a.rho_hat):
            np.testing.assert_allclose(a.rho_hat**M, s.rho_hat, rtol=1e-10)
        assert a.s_bar >= s.s_bar
        if held:
            assert a.s_bar == s.s_bar
            np.testing.assert_allclose(a.e_bar, s.e_bar, rtol=1e-12)
