"""Thresholds of paper Definition 1 (its defaults) and the window-persistence counts: what the
category rules (:mod:`aurora_flow.supervision.categories`) and the classifier
(:mod:`aurora_flow.supervision.classifier`) compare the window metrics with."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator


class SupervisorThresholds(BaseModel):
    """Thresholds of Definition 1 (paper defaults) and the window-persistence counts."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    tau: float | None = Field(None, gt=0, description="degradation threshold on ē_w; None: calibrate")
    tau_factor: float = Field(2.0, gt=1, description="τ = tau_factor · q(ē_w) of the healthy windows (calibration)")
    tau_quantile: float = Field(0.9, gt=0, le=1, description="the quantile q of the calibration windows' ē_w")
    tau_floor: float = Field(0.01, ge=0, description="lower bound on a calibrated τ")
    calibration_windows: int = Field(20, ge=1)
    e_hi: float = Field(0.10, gt=0)
    rho_lo: float = Field(0.05, gt=0)
    rho_hi: float = Field(0.15, gt=0)
    theta_thr_deg: float = Field(15.0, gt=0, lt=90)
    rank_margin_min: int = Field(2, ge=1)
    rank_margin_frac: float = Field(0.2, ge=0)
    c2_rank_slack: int = Field(1, ge=0, description="C2 needs rank ≤ r + slack")
    saturation_hi: float = Field(0.3, ge=0, le=1)
    c3_gain_cause: bool = Field(False, description=(
        "C3 also on an accurate ROM with ē_w > e_hi and neither saturation nor a margin deficit (the "
        "controller's gain is insufficient: ρ ← c3_decrease·ρ); False: Definition 1's two causes only, "
        "such a window is indeterminate"))
    c1_windows: int = Field(3, ge=1)
    c2_windows: int = Field(3, ge=2, description="strict increase of ρ̄ over this many windows")
    c3_windows: int = Field(2, ge=1)
    indeterminate_limit: int = Field(5, ge=0, description="escalate after more than this many")
    instability_rho: float = Field(1.02, gt=0)
    instability_windows: int = Field(2, ge=1)

    @model_validator(mode="after")
    def _ordered(self) -> SupervisorThresholds:
        if not self.rho_lo <= self.rho_hi:
            raise ValueError(f"rho_lo ({self.rho_lo}) must not exceed rho_hi ({self.rho_hi})")
        return self

    def rank_margin(self, r: int) -> int:
        """max(2, ⌈0.2 r⌉) with the configured constants."""
        return max(self.rank_margin_min, math.ceil(self.rank_margin_frac * r - 1e-12))
