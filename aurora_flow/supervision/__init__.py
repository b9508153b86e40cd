"""Supervisory adaptation (paper Sec. 4.4): online window monitor, Definition-1 classifier,
Theorem-1 switching supervisor.

The names below are imported on first use, so reading the category table
(:mod:`aurora_flow.supervision.categories`, e.g. for the CLI's choices) stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DegradationClassifier": "classifier",
    "Diagnosis": "classifier",
    "SupervisorThresholds": "thresholds",
    "WindowMetrics": "monitor",
    "WindowMonitor": "monitor",
    "DwellTime": "switching",
    "SwitchEvent": "switching",
    "SwitchSupervisor": "switching",
    "dwell_time": "switching",
    "switch_dwell": "switching",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
