"""Where the robot descriptions live and how a URDF is prepared for dynamics only.

example-robot-data ships no Python module, only files under its cmeel prefix, so the share
directory is found through the installed distribution
(``importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")``);
nothing is downloaded. A URDF is read as XML and reduced to what rigid-body dynamics needs:

- ``<visual>`` and ``<collision>`` elements are dropped, so no ``package://`` mesh is ever
  opened (Pinocchio and MuJoCo both parse the same stripped text);
- joints named for locking can be turned ``fixed`` (MuJoCo has no reduced models; Pinocchio
  locks with ``buildReducedModel`` on the unmodified joints instead);
- a link inertia that is not physical — a negative principal moment, or principal moments
  violating the triangle inequality — is replaced by its diagonal when that is physical, and
  the link is reported. Shipped TIAGo has two such links, the 1 mg base antennas, whose
  product ixy = 6.1e-8 exceeds ixx and iyy (eigenvalues −3.5e-8, 3.5e-8, 9.1e-8 kg m²),
  which MuJoCo rejects ("inertia must have positive eigenvalues"); their diagonal is valid.
  The change to the base inertia is below 1e-7 kg m², and both engines see the same repair.
"""

from __future__ import annotations

import importlib.metadata
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: URDF of each robot, relative to ``<share>/example-robot-data/robots``.
ROBOT_URDFS: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "tiago": "tiago_description/robots/tiago.urdf",
    "iris": "iris_description/robots/iris.urdf",
}

#: Relative tolerance of the physical-inertia test (principal moments of order 1e-8 kg m²
#: are compared against round-off of the URDF's printed digits).
_INERTIA_RTOL = 1e-9


def share_dir() -> Path:
    """``cmeel.prefix/share`` of the installed example-robot-data distribution.

    Raises ``ImportError`` when the package is not installed and ``FileNotFoundError`` when its
    data folder is missing.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ImportError("example-robot-data is not installed (pip install 'aurora-flow[robots]')") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise FileNotFoundError(f"example-robot-data is installed but {share}/example-robot-data/robots is missing")
    return share


def urdf_path(robot: str) -> Path:
    """The shipped URDF file of ``robot`` (a key of :data:`ROBOT_URDFS`)."""
    if robot not in ROBOT_URDFS:
        raise KeyError(f"unknown robot {robot!r} (known: {', '.join(sorted(ROBOT_URDFS))})")
    path = share_dir() / "example-robot-data" / "robots" / ROBOT_URDFS[robot]
    if not path.is_file():
        raise FileNotFoundError(f"URDF of {robot!r} not found at {path}")
    return path


@dataclass(frozen=True)
class PreparedURDF:
    """URDF text stripped of geometry, with the links whose inertia was repaired."""

    xml: str
    repaired_links: tuple[str, ...]
    fixed_joints: tuple[str, ...]


def _inertia_matrix(element: ET.Element) -> np.ndarray:
    g = {k: float(element.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    return np.array([[g["ixx"], g["ixy"], g["ixz"]],
                     [g["ixy"], g["iyy"], g["iyz"]],
                     [g["ixz"], g["iyz"], g["izz"]]])


def physical_inertia(inertia: np.ndarray) -> bool:
    """Whether a 3×3 rotational inertia is symmetric positive semidefinite with principal
    moments obeying the triangle inequality (I₁ + I₂ ≥ I₃), up to a relative round-off."""
    w = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    tol = _INERTIA_RTOL * max(float(np.max(np.abs(w))), 1e-300)
    return bool(w[0] >= -tol and w[0] + w[1] >= w[2] - tol)


def prepare_urdf(path: str | Path, fixed_joints: Iterable[str] = ()) -> PreparedURDF:
    """Read ``path``, drop visual/collision elements, turn ``fixed_joints`` fixed (their
    ``<origin>`` stays, i.e. the joint is frozen at q = 0) and repair unphysical inertias.

    Raises ``KeyError`` for a joint name the URDF does not have and ``ValueError`` for an
    unphysical inertia whose diagonal is unphysical too.
    """
    root = ET.parse(path).getroot()
    repaired: list[str] = []
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
        inertia = link.find("inertial/inertia")
        if inertia is None or physical_inertia(_inertia_matrix(inertia)):
            continue
        if not physical_inertia(np.diag(np.diag(_inertia_matrix(inertia)))):
            raise ValueError(f"link {link.get('name')!r} of {path} has an unphysical inertia and so has its diagonal")
        for key in ("ixy", "ixz", "iyz"):
            inertia.set(key, "0")
        repaired.append(str(link.get("name")))
    wanted = list(fixed_joints)
    joints = {j.get("name"): j for j in root.findall("joint")}
    missing = [name for name in wanted if name not in joints]
    if missing:
        raise KeyError(f"{path} has no joints {missing}")
    for name in wanted:
        joint = joints[name]
        joint.set("type", "fixed")
        for tag in ("limit", "dynamics", "mimic", "axis"):
            for element in joint.findall(tag):
                joint.remove(element)
    return PreparedURDF(ET.tostring(root, encoding="unicode"), tuple(repaired), tuple(wanted))


def joint_names(xml: str, types: Iterable[str] = ("revolute", "continuous", "prismatic")) -> list[str]:
    """Names of the URDF joints of the given types, in document order."""
    kinds = set(types)
    return [str(j.get("name")) for j in ET.fromstring(xml).findall("joint") if j.get("type") in kinds]
