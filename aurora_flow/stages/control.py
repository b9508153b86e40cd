"""Control stage (the paper's Control Agent): synthesize a controller on the ROM and verify it.

Named checks, thresholds from ``control.verification`` (paper Sec. 3.1; READING-NOTES 1):

- ``closed_loop_spectral_radius``: ρ(A_d − B_d K) below 0.98 or the sample-time-consistent
  equivalent (decay-rate margin relative to the full model's slowest rate 1/τ_dom);
- SISO (m = p = 1): ``gain_margin_db`` > 6 dB and ``phase_margin_deg`` > 30°;
- MIMO: ``sigma_min_return_difference`` = min_ω σ_min(I + L(e^{jωTs})) > 0.5, the loop L
  broken at the plant input on a log grid refined at the loop's resonances.

With ``verification.enforce`` a failed check is a :class:`StageFailure`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from aurora_flow.algorithms.frequency import discrete_frequency_response
from aurora_flow.algorithms.margins import frequency_grid, mimo_min_singular_value, siso_margins
from aurora_flow.algorithms.metrics import continuous_eigenvalues, spectral_radius
from aurora_flow.algorithms.stability import consistent_radius_bound
from aurora_flow.contracts import Check, Controller, Dataset, LinearROM, LinearSystem, StageFailure
from aurora_flow.graph import StageOutput
from aurora_flow.stages._common import plugin_and_params


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    rom: LinearROM = inputs["rom"]
    data: Dataset = inputs["data"]
    system: LinearSystem = inputs["system"]
    plugin, params = plugin_and_params("controller", config)
    controller = plugin.design(rom, data, system.metadata, params)
    checks = verify(controller, rom, system, config["verification"])
    if config["verification"].get("enforce") and not all(c.passed for c in checks):
        raise StageFailure("control", f"{controller.name} failed verification", checks)
    report = {"controller": controller.name, **controller.summary(), "verification": [c.to_dict() for c in checks]}
    return StageOutput(controller, report)


def verify(controller: Controller, rom: LinearROM, system: LinearSystem, limits: Mapping[str, Any]) -> list[Check]:
    """The Control Agent's checks (see module docstring)."""
    Ts = rom.sample_time
    bound, reason = consistent_radius_bound(limits["spectral_radius_max"], Ts, 1.0 / system.metadata.dominant_time_constant)
    Acl = controller.closed_loop_matrix()
    checks = [Check.compare("closed_loop_spectral_radius", spectral_radius(Acl), bound, "<", reason)]

    AL, BL, CL, DL = controller.loop_state_space()
    if BL.shape[1] == 1 and CL.shape[0] == 1 and system.p == 1:
        margins = siso_margins(AL, BL, CL, DL, Ts)
        checks.append(Check.compare("gain_margin_db", margins.gain_margin_db, limits["gain_margin_db_min"], ">"))
        checks.append(Check.compare("phase_margin_deg", margins.phase_margin_deg, limits["phase_margin_deg_min"], ">"))
    else:
        poles = continuous_eigenvalues(np.linalg.eigvals(AL), Ts)
        poles = poles[np.isfinite(poles) & (np.abs(poles) > 0)]
        omegas = frequency_grid(poles=poles if poles.size else None, Ts=Ts,
                                w_min=None if poles.size else 1e-3 / Ts)
        L = discrete_frequency_response(AL, BL, CL, DL, Ts, omegas)
        checks.append(Check.compare("sigma_min_return_difference", mimo_min_singular_value(L),
                                    limits["sigma_min_min"], ">", f"min over {omegas.size} frequencies of σ_min(I + L)"))
    return checks
