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
    quick: bool = False

    def pipeline(self, root: Path) -> Path:
        return root / f"{self.key}.yaml"

    def expert(self, root: Path) -> Path:
        return root / "expert" / f"{self.key}.yaml" if self.has_expert_file else self.pipeline(root)


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("cdplayer", "CD player", True, True),
    Benchmark("building", "Building", True, True, quick=True),
    Benchmark("iss1r", "ISS 1R", True, True),
    Benchmark("iss12a", "ISS 12A", True, True),
    Benchmark("steel_profile", "Steel profile", True, True),
    Benchmark("panda", "7-DOF manipulator (Panda)", False, True),
    Benchmark("tiago", "Mobile manipulator (TIAGo)", False, True),
    Benchmark("quadrotor", "Quadrotor", False, False),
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
