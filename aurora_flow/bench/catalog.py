"""The paper's eight benchmarks as ``aurora bench`` runs them: which pipeline files design each
one, which file is its expert baseline, and which run in ``--quick``.

A benchmark's AURORA design is ``<pipelines>/<key>.yaml`` (GS, RLS-A and AURORA are that file's
``supervision.mode``s, through ``aurora compare``); its expert baseline is
``<pipelines>/expert/<key>.yaml`` run static, or the design file itself where the paper's expert
design is the one AURORA chose (the quadrotor: EDMDc with nonlinear MPC). ``--quick`` runs the
small systems only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Benchmark:
    key: str
    label: str
    linear: bool
    has_expert_file: bool
    #: what a user would tell the Central Agent (``aurora design``) about this benchmark
    description: str
    quick: bool = False

    def pipeline(self, root: Path) -> Path:
        return root / f"{self.key}.yaml"

    def expert(self, root: Path) -> Path:
        return root / "expert" / f"{self.key}.yaml" if self.has_expert_file else self.pipeline(root)


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("cdplayer", "CD player", True, True,
              "Radial tracking of a CD player's optical pickup arm, two inputs and two outputs, "
              "robust to ±20 % changes of mass and damping."),
    Benchmark("building", "Building", True, True,
              "Vibration suppression of a building under a ground disturbance, one actuator and one "
              "sensor, robust to ±20 % changes of mass and damping.", quick=True),
    Benchmark("iss1r", "ISS 1R", True, True,
              "Attitude tracking of the ISS component 1R, a lightly damped flexible structure with three "
              "inputs and three outputs, robust to ±20 % changes of mass and damping."),
    Benchmark("iss12a", "ISS 12A", True, True,
              "Robust attitude tracking of the ISS component 12A, closely spaced flexible modes, three "
              "inputs and three outputs, robust to ±20 % changes of mass and damping."),
    Benchmark("steel_profile", "Steel profile", True, True,
              "Thermal regulation of a steel profile cooled by seven nozzles, six temperature sensors, "
              "robust to ±20 % changes of the thermal conductivity."),
    Benchmark("panda", "7-DOF manipulator (Panda)", False, True,
              "Joint trajectory tracking of a 7-DOF flexible-joint manipulator with torque limits, "
              "robust to ±20 % payload mass and link damping."),
    Benchmark("tiago", "Mobile manipulator (TIAGo)", False, True,
              "Whole-body control of a mobile manipulator, seven arm joints and the base, robust to "
              "±20 % payload mass and link damping."),
    Benchmark("quadrotor", "Quadrotor", False, False,
              "Aggressive trajectory tracking of a quadrotor with four rotors, robust to ±20 % changes of "
              "the rotor constants."),
)

BY_KEY = {b.key: b for b in BENCHMARKS}

#: the paper's routing experiment: the four linear systems and the 7-DOF manipulator
ROUTING_SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a", "panda")
#: the paper's Table "Dwell-time verification": the linear systems it lists
DWELL_SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a")
#: the paper's Figure "Tracking responses": one representative system per category (linear,
#: nonlinear robot, distributed parameter); the first selected system when none of them is
RESPONSE_SYSTEMS = ("iss1r", "panda", "steel_profile")
#: the paper's ablation systems
ABLATION_SYSTEMS = ("building", "panda", "steel_profile")


def select(keys: str | None, quick: bool) -> list[Benchmark]:
    """The benchmarks named in ``keys`` (comma-separated), else the quick set or all eight."""
    if keys:
        names = [k.strip() for k in keys.split(",") if k.strip()]
        unknown = [k for k in names if k not in BY_KEY]
        if unknown:
            raise KeyError(f"unknown benchmark {', '.join(map(repr, unknown))} "
                           f"(expected some of {', '.join(BY_KEY)})")
        return [BY_KEY[k] for k in names]
    return [b for b in BENCHMARKS if b.quick or not quick]
