"""Supervisory adaptation (paper Sec. 4.4): online window monitor, Definition-1 classifier,
Theorem-1 switching supervisor."""

from aurora_flow.supervision.classifier import DegradationClassifier, Diagnosis, SupervisorThresholds
from aurora_flow.supervision.monitor import WindowMetrics, WindowMonitor
from aurora_flow.supervision.switching import (
    DwellTime,
    SwitchEvent,
    SwitchSupervisor,
    dwell_time,
    switch_dwell,
)

__all__ = [
    "DegradationClassifier",
    "Diagnosis",
    "DwellTime",
    "SupervisorThresholds",
    "SwitchEvent",
    "SwitchSupervisor",
    "WindowMetrics",
    "WindowMonitor",
    "dwell_time",
    "switch_dwell",
]
