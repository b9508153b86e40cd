"""Spectral-radius bounds made consistent with the sample time (docs/readings.md §1).

A fixed bound ρ̄ on a discrete spectral radius at sample time Ts demands the continuous
decay rate α̅ = −ln(ρ̄)/Ts (≈ 2 s⁻¹ for ρ̄ = 0.98, Ts = 0.01 s). When a reference decay rate
α_ref (the full model's slowest relevant rate, 1/τ_dom) cannot meet that, the bound is
inconsistent; the equivalent continuous-time check "decays at least at ``margin``·α_ref" is
used instead, i.e. ρ < exp(−margin·α_ref·Ts). Cost: O(1).
"""

from __future__ import annotations

import math


def consistent_radius_bound(
    paper_bound: float, sample_time: float, reference_decay_rate: float, margin: float = 0.5
) -> tuple[float, str]:
    """The bound to apply and why (see module docstring).

    Returns ``(paper_bound, reason)`` when margin·α_ref ≥ −ln(paper_bound)/Ts, else
    ``(exp(−margin·α_ref·Ts), reason)``.
    """
    if not (0.0 < paper_bound < 1.0) or sample_time <= 0 or reference_decay_rate <= 0:
        raise ValueError("need 0 < paper_bound < 1, sample_time > 0 and reference_decay_rate > 0")
    demanded = -math.log(paper_bound) / sample_time
    achievable = margin * reference_decay_rate
    if achievable >= demanded:
        return paper_bound, f"paper bound {paper_bound} (decay rate {demanded:.3g}/s) is consistent with Ts={sample_time:g}s"
    bound = math.exp(-achievable * sample_time)
    return bound, (
        f"paper bound {paper_bound} demands decay rate {demanded:.3g}/s at Ts={sample_time:g}s, but the full model's "
        f"slowest rate is {reference_decay_rate:.3g}/s; using the equivalent continuous-time check "
        f"(decay rate ≥ {achievable:.3g}/s ⇔ ρ < {bound:.8f})"
    )
