"""``matrix_file``: bring your own linear system E ẋ = A x + B u, y = C x + D u from a file.

``path`` is a ``.mat`` file (``scipy.io.loadmat``), a ``.npz`` file (``numpy.savez``; dense
arrays by key), or a directory of MatrixMarket files, one per matrix (``format: mtx``). The
variable names ``a``, ``b``, ``c`` (required) and ``d``, ``e`` (optional) name the matrices:
keys in a ``.mat``/``.npz``, file names in a directory (``A`` also finds ``A.mtx`` or a
unique ``*.A`` such as ``rail_1357_c60.A``, or ``*.A.mtx``). Sparse stays sparse.

A relative ``path`` is looked for under the pipeline's ``data_dir``, then under
``AURORA_DATA_DIR``, then relative to the working directory.

Metadata the file cannot say is declared in the YAML (``name``, ``origin``, time constants,
``sample_time``, ``input_limits``, ``objective``); missing time constants are computed from the
poles with the relevance rule of ``_structure`` (dense, so only for N ≤ 2000 — give them
for larger systems). Physical parameters are declared as lists of affine terms whose
operators are further matrices of the file::

    parameters:
      - {name: stiffness, nominal: 1.0, unit: relative,
         terms: [{matrix: A, function: linear, variable: A_K}]}
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.contracts import (PIPELINE_RELATIVE_PATH, AffineTerm, LinearSystem, PhysicalParameter, PluginParams,
                                   SystemMetadata, SystemOutline, SystemPlugin)
from aurora_flow.datasets import DataNotFoundError, read_matrix_file
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.systems._structure import default_sample_time, time_scales

DENSE_EIG_LIMIT = 2000


class TermSpec(PluginParams):
    matrix: Literal["A", "B", "E"]
    function: Literal["linear", "inverse", "sqrt", "inv_sqrt"]
    variable: str = Field(min_length=1, description="matrix of the file used as the term's operator")


class ParameterSpec(PluginParams):
    name: str = Field(min_length=1)
    nominal: float = 1.0
    unit: str = ""
    description: str = ""
    terms: list[TermSpec] = Field(min_length=1)


class MatrixFileParams(PluginParams):
    path: str = Field(min_length=1, json_schema_extra=PIPELINE_RELATIVE_PATH,
                      description=".mat / .npz file, or a directory of MatrixMarket files (a relative path: "
                                  "next to the pipeline file first)")
    format: Literal["auto", "mat", "npz", "mtx"] = "auto"
    a: str = "A"
    b: str = "B"
    c: str = "C"
    d: str | None = Field(default=None, description="default: 'D' if present, else zero")
    e: str | None = Field(default=None, description="default: 'E' if present, else an ODE")
    name: str = "matrix_file"
    origin: Literal["ODE", "PDE"] = "ODE"
    objective: str = "regulation"
    sample_time: float | None = Field(default=None, gt=0.0)
    dominant_time_constant: float | None = Field(default=None, gt=0.0)
    fastest_time_constant: float | None = Field(default=None, gt=0.0)
    input_limits: float | list[float] | None = Field(default=None, description="|u_j| ≤ limit (one or per input)")
    parameters: list[ParameterSpec] = Field(default_factory=list)


def resolve_path(path: str, data_dir: str | None) -> Path:
    """The file or directory ``path`` (module docstring: search order)."""
    p = Path(path).expanduser()
    if p.is_absolute():
        candidates = [p]
    else:
        bases = [Path(data_dir)] if data_dir else []
        if os.environ.get("AURORA_DATA_DIR"):
            bases.append(Path(os.environ["AURORA_DATA_DIR"]))
        candidates = [base / p for base in bases] + [Path.cwd() / p]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    raise DataNotFoundError(
        f"matrix_file: '{path}' not found (looked for {', '.join(str(c) for c in candidates)}); give an absolute "
        "path, or a path relative to the pipeline's data_dir or AURORA_DATA_DIR")


def header_shapes(path: Path, fmt: str, names: tuple[str, ...]) -> dict[str, tuple[int, int]]:
    """Shapes of the matrices ``names`` of a ``.mat``, ``.npz`` or MatrixMarket directory that
    exist, read from their headers only (``scipy.io.whosmat``, the ``.npy`` headers inside the
    zip, ``scipy.io.mminfo``)."""
    import zipfile

    import scipy.io

    fmt = _format(path, fmt)
    if fmt == "mat":
        found = {name: shape for name, shape, _ in scipy.io.whosmat(str(path))}
    elif fmt == "npz":
        found = {}
        with zipfile.ZipFile(path) as archive:
            members = {Path(n).stem: n for n in archive.namelist() if n.endswith(".npy")}
            if {"data", "indices", "indptr", "shape"} <= members.keys():  # scipy.sparse.save_npz: one matrix
                with archive.open(members["shape"]) as f:
                    found["matrix"] = tuple(np.lib.format.read_array(f))
            else:
                for name, member in members.items():
                    with archive.open(member) as f:
                        version = np.lib.format.read_magic(f)
                        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                            np.lib.format.read_array_header_2_0
                        found[name] = read(f)[0]
    else:
        source = _Source(path, "mtx")
        found = {name: scipy.io.mminfo(str(f))[:2] for name in names if (f := source._mtx_file(name)) is not None}
    return {name: _as_matrix_shape(shape) for name, shape in found.items() if name in names}


def _as_matrix_shape(shape: tuple[int, ...]) -> tuple[int, int]:
    """The 2-D shape numpy's ``atleast_2d`` gives (a vector is one row)."""
    dims = tuple(int(d) for d in shape)
    return dims[:2] if len(dims) >= 2 else ((1, dims[0]) if dims else (1, 1))


def _format(path: Path, fmt: str) -> str:
    if fmt == "auto":
        return "mtx" if path.is_dir() else {".mat": "mat", ".npz": "npz"}.get(path.suffix.lower(), "mtx")
    return fmt


class _Source:
    """Variables of one file, or of a directory of MatrixMarket files, by name."""

    def __init__(self, path: Path, fmt: str) -> None:
        fmt = _format(path, fmt)
        self.path, self.fmt = path, fmt
        self._vars = read_matrix_file(path) if fmt in ("mat", "npz") else None

    def _mtx_file(self, name: str) -> Path | None:
        directory = self.path if self.path.is_dir() else self.path.parent
        for candidate in (directory / name, directory / f"{name}.mtx"):
            if candidate.is_file():
                return candidate
        hits = sorted(directory.glob(f"*.{name}")) or sorted(directory.glob(f"*.{name}.mtx"))
        return hits[0] if len(hits) == 1 else None

    def has(self, name: str) -> bool:
        return name in self._vars if self._vars is not None else self._mtx_file(name) is not None

    def get(self, name: str):
        import scipy.sparse as sp

        if not self.has(name):
            known = ", ".join(sorted(self._vars)) if self._vars is not None else "MatrixMarket files in the directory"
            raise KeyError(f"matrix_file: no matrix {name!r} in {self.path} (available: {known})")
        M = self._vars[name] if self._vars is not None else read_matrix_file(self._mtx_file(name))["matrix"]
        return sp.csr_matrix(M, dtype=float) if sp.issparse(M) else np.atleast_2d(np.asarray(M, dtype=float))


class MatrixFile(SystemPlugin):
    name: ClassVar[str] = "matrix_file"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = MatrixFileParams
    description: ClassVar[str] = "your own linear system from a .mat, .npz or MatrixMarket file"

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        assert isinstance(params, MatrixFileParams)
        resolve_path(params.path, data_dir)

    def source_digest(self, params: PluginParams, data_dir: str | None = None) -> str | None:
        """SHA-256 of the file (of every file of a MatrixMarket directory, by name)."""
        import hashlib

        assert isinstance(params, MatrixFileParams)
        path = resolve_path(params.path, data_dir)
        files = sorted(f for f in path.iterdir() if f.is_file()) if path.is_dir() else [path]
        digest = hashlib.sha256()
        for f in files:
            digest.update(f.name.encode() + b"\0" + hashlib.sha256(f.read_bytes()).digest())
        return digest.hexdigest()

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        """N and the declared parameters, from the file's headers (no matrix is loaded): the
        named matrices must exist and fit together, or validation names what is wrong."""
        assert isinstance(params, MatrixFileParams)
        path = resolve_path(params.path, data_dir)
        names = {"A": params.a, "B": params.b, "C": params.c}
        shapes = header_shapes(path, params.format, (params.a, params.b, params.c, params.d or "D", params.e or "E"))
        missing = [name for name in names.values() if name not in shapes]
        if missing:
            raise ValueError(f"{path}: no matrix {', '.join(map(repr, missing))} (found of A, B, C, D, E: "
                             f"{', '.join(sorted(shapes)) or 'none'})")
        A, B, C = (shapes[names[k]] for k in ("A", "B", "C"))
        n = A[0]
        optional = {k: shapes.get(v) for k, v in (("D", params.d or "D"), ("E", params.e or "E"))}
        expected = {"A": (n, n), "B": (n, B[1]), "C": (C[0], n), "D": (C[0], B[1]), "E": (n, n)}
        found = {"A": A, "B": B, "C": C, **{k: v for k, v in optional.items() if v is not None}}
        wrong = [f"{k} {found[k]} (expected {expected[k]})" for k in found if found[k] != expected[k]]
        if wrong:
            raise ValueError(f"{path}: inconsistent shapes: {', '.join(wrong)}")
        return SystemOutline(n_states=n, parameters=tuple(ps.name for ps in params.parameters))

    def build(self, params: PluginParams, data_dir: str | None = None) -> LinearSystem:
        import scipy.sparse as sp

        assert isinstance(params, MatrixFileParams)
        src = _Source(resolve_path(params.path, data_dir), params.format)
        A, B, C = src.get(params.a), src.get(params.b), src.get(params.c)
        D = _optional(src, params.d, "D")
        E = _optional(src, params.e, "E")
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or (E is not None and E.shape != (n, n)):
            raise ValueError(f"matrix_file: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}"
                             + (f", E {E.shape}" if E is not None else ""))
        m, p = B.shape[1], C.shape[0]
        if D is not None:
            D = D.toarray() if sp.issparse(D) else D
            if D.shape != (p, m):
                raise ValueError(f"matrix_file: D has shape {D.shape}, expected {(p, m)}")
        tau_dom, tau_fast = params.dominant_time_constant, params.fastest_time_constant
        if tau_dom is None or tau_fast is None:
            if n > DENSE_EIG_LIMIT:
                raise ValueError(f"matrix_file: N = {n} > {DENSE_EIG_LIMIT}; declare dominant_time_constant and "
                                 "fastest_time_constant in the params")
            computed = time_scales(A, B, C, E)
            tau_dom, tau_fast = tau_dom or computed[0], tau_fast or computed[1]
        meta = SystemMetadata(
            name=params.name, linear=True, origin=params.origin, n_states=n, n_inputs=m, n_outputs=p,
            descriptor=E is not None, sample_time=params.sample_time or default_sample_time(tau_fast),
            dominant_time_constant=tau_dom, fastest_time_constant=tau_fast,
            input_limits=_limits(params.input_limits, m), objective=params.objective,
            description=f"linear system from {src.path}",
        )
        parameters = tuple(
            PhysicalParameter(ps.name, ps.nominal, ps.unit, ps.description,
                              tuple(AffineTerm(t.matrix, t.function, _operator(src, t, n, m)) for t in ps.terms))
            for ps in params.parameters
        )
        if E is None and any(t.matrix == "E" for ps in params.parameters for t in ps.terms):
            raise ValueError("matrix_file: a parameter acts on E but the system has no E")
        return LinearSystem(A=A, B=B, C=C, metadata=meta, D=D, E=E, parameters=parameters)


def _optional(src: _Source, name: str | None, default: str):
    if name is not None:
        return src.get(name)
    return src.get(default) if src.has(default) else None


def _operator(src: _Source, term: TermSpec, n: int, m: int):
    M = src.get(term.variable)
    expected = (n, m) if term.matrix == "B" else (n, n)
    if M.shape != expected:
        raise ValueError(f"matrix_file: term operator {term.variable!r} has shape {M.shape}, "
                         f"expected {expected} for matrix {term.matrix}")
    return M


def _limits(spec: float | list[float] | None, m: int) -> tuple[tuple[float, float], ...] | None:
    if spec is None:
        return None
    values = [float(spec)] * m if isinstance(spec, (int, float)) else [float(v) for v in spec]
    if len(values) != m or any(v <= 0 for v in values):
        raise ValueError(f"matrix_file: input_limits needs {m} positive values")
    return tuple((-v, v) for v in values)


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [MatrixFile()]
