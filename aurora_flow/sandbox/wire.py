"""The sandbox wire format: what crosses between the parent and a sandboxed child.

A message is one frame: ``MAGIC``, the header and payload lengths (``<QQ``), a JSON header
and a payload of raw array bytes. The header holds a *skeleton* in which arrays, sparse
matrices, bytes and the contract's dataclasses are tagged objects:

- ``{"$a": i}`` — array ``i`` of the header's ``arrays`` list (dtype from :data:`DTYPES`, shape,
  offset and length in the payload), read with ``numpy.frombuffer``: no pickle, no object
  dtype, so decoding never runs code;
- ``{"$sparse": "csr", ...}``, ``{"$bytes": i}``, ``{"$t": [...]}`` (a tuple), ``{"$f": "nan"}``;
- ``{"$dc": name, "f": {...}}`` — a dataclass among :data:`DATACLASSES` (the contract's value
  types), rebuilt through its own constructor; any other name is an error.

The reader enforces a header size, a payload size, a nesting depth and a node count
(:class:`WireLimits`), so an answer cannot exhaust the parent or crash it with a deep
structure: every violation is a :class:`ProtocolError`.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import struct
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np
import scipy.sparse as sp

from aurora_flow import contracts

MAGIC = b"AUW1"
_LENGTHS = struct.Struct("<QQ")
DTYPES = frozenset({"|b1", "|i1", "|u1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8", "<f4", "<f8", "<c8", "<c16"})
DATACLASSES: dict[str, type] = {cls.__name__: cls for cls in (
    contracts.Check, contracts.AffineTerm, contracts.PhysicalParameter, contracts.SystemMetadata,
    contracts.LinearSystem, contracts.Trajectory, contracts.Dataset, contracts.ExcitationSignal,
    contracts.LinearROM)}


class ProtocolError(RuntimeError):
    """A frame that breaks the wire format or its limits."""


@dataclass(frozen=True)
class WireLimits:
    header_bytes: int = 8 * 2**20
    payload_bytes: int = 512 * 2**20
    depth: int = 64
    nodes: int = 200_000


# --------------------------------------------------------------------------- encoding


class _Encoder:
    def __init__(self) -> None:
        self.arrays: list[dict[str, Any]] = []
        self.chunks: list[bytes] = []
        self.offset = 0

    def array(self, a: np.ndarray) -> dict[str, int]:
        a = np.ascontiguousarray(a)
        dtype = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
        a = a.astype(dtype, copy=False)
        if a.dtype.str not in DTYPES:
            raise TypeError(f"array dtype {a.dtype} cannot cross the sandbox boundary")
        raw = a.tobytes()
        self.arrays.append({"dtype": a.dtype.str, "shape": list(a.shape), "offset": self.offset, "nbytes": len(raw)})
        self.chunks.append(raw)
        self.offset += len(raw)
        return {"$a": len(self.arrays) - 1}

    def encode(self, obj: Any) -> Any:
        if obj is None or isinstance(obj, (bool, str)):
            return obj
        if isinstance(obj, (int, np.integer)) and not isinstance(obj, bool):
            return int(obj)
        if isinstance(obj, (float, np.floating)):
            return float(obj) if math.isfinite(obj) else {"$f": repr(float(obj))}
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.ndarray):
            return self.array(obj)
        if sp.issparse(obj):
            m = sp.csr_matrix(obj)
            return {"$sparse": "csr", "shape": list(m.shape), "data": self.array(m.data),
                    "indices": self.array(m.indices), "indptr": self.array(m.indptr)}
        if isinstance(obj, (bytes, bytearray)):
            return {"$bytes": self.array(np.frombuffer(bytes(obj), dtype=np.uint8))["$a"]}
        if isinstance(obj, tuple):
            return {"$t": [self.encode(v) for v in obj]}
        if isinstance(obj, list):
            return [self.encode(v) for v in obj]
        if isinstance(obj, dict) or hasattr(obj, "items") and hasattr(obj, "keys"):
            if not all(isinstance(k, str) for k in obj.keys()):
                raise TypeError("only str keys cross the sandbox boundary")
            return {("$" + k if k.startswith("$") else k): self.encode(v) for k, v in obj.items()}
        for name, cls in DATACLASSES.items():
            if isinstance(obj, cls):
                return {"$dc": name, "f": {f.name: self.encode(getattr(obj, f.name)) for f in dataclasses.fields(cls)}}
        raise TypeError(f"{type(obj).__name__} cannot cross the sandbox boundary")


def dumps(message: Any) -> bytes:
    """One frame holding ``message``."""
    enc = _Encoder()
    skeleton = enc.encode(message)
    header = json.dumps({"body": skeleton, "arrays": enc.arrays}, allow_nan=False,
                        separators=(",", ":")).encode("utf-8")
    return b"".join([MAGIC, _LENGTHS.pack(len(header), enc.offset), header, *enc.chunks])


# --------------------------------------------------------------------------- decoding


def frame_lengths(prefix: bytes, limits: WireLimits) -> tuple[int, int]:
    """Header and payload lengths from a frame's first 20 bytes, checked against ``limits``."""
    if prefix[:4] != MAGIC:
        raise ProtocolError("not a sandbox frame (bad magic)")
    header_len, payload_len = _LENGTHS.unpack(prefix[4:20])
    if header_len > limits.header_bytes:
        raise ProtocolError(f"header of {header_len} bytes exceeds {limits.header_bytes}")
    if payload_len > limits.payload_bytes:
        raise ProtocolError(f"payload of {payload_len} bytes exceeds {limits.payload_bytes}")
    return header_len, payload_len


PREFIX_BYTES = 4 + _LENGTHS.size


def loads(header: bytes, payload: bytes, limits: WireLimits = WireLimits()) -> Any:
    """The message of a frame's header and payload (see module docstring for the checks)."""
    try:
        doc = json.loads(header.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ProtocolError(f"unreadable header: {type(exc).__name__}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("arrays"), list) or "body" not in doc:
        raise ProtocolError("header must be {'body': ..., 'arrays': [...]}")
    arrays = [_array(spec, payload) for spec in doc["arrays"]]
    return _Decoder(arrays, limits).decode(doc["body"], 0)


def _array(spec: Any, payload: bytes) -> np.ndarray:
    try:
        dtype, shape, offset, nbytes = spec["dtype"], [int(s) for s in spec["shape"]], int(spec["offset"]), int(spec["nbytes"])
    except (TypeError, KeyError, ValueError):
        raise ProtocolError("malformed array descriptor") from None
    if dtype not in DTYPES or any(s < 0 for s in shape) or offset < 0 or offset + nbytes > len(payload):
        raise ProtocolError(f"array descriptor out of bounds or dtype {dtype!r} not allowed")
    dt = np.dtype(dtype)
    if math.prod(shape) * dt.itemsize != nbytes:
        raise ProtocolError("array length does not match its shape")
    return np.frombuffer(payload, dtype=dt, count=math.prod(shape), offset=offset).reshape(shape).copy()


class _Decoder:
    def __init__(self, arrays: list[np.ndarray], limits: WireLimits) -> None:
        self.arrays, self.limits, self.count = arrays, limits, 0

    def ref(self, node: Any) -> np.ndarray:
        if not isinstance(node, dict) or not isinstance(node.get("$a"), int) or not 0 <= node["$a"] < len(self.arrays):
            raise ProtocolError("bad array reference")
        return self.arrays[node["$a"]]

    def decode(self, node: Any, depth: int) -> Any:
        self.count += 1
        if depth > self.limits.depth or self.count > self.limits.nodes:
            raise ProtocolError("message nests too deep or holds too many values")
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            return [self.decode(v, depth + 1) for v in node]
        if not isinstance(node, dict):
            raise ProtocolError(f"unexpected JSON value {type(node).__name__}")
        if "$a" in node:
            return self.ref(node)
        if "$t" in node:
            return tuple(self.decode(v, depth + 1) for v in _list(node["$t"]))
        if "$f" in node:
            if node["$f"] not in ("nan", "inf", "-inf"):
                raise ProtocolError("bad float tag")
            return float(node["$f"])
        if "$bytes" in node:
            return self.ref({"$a": node["$bytes"]}).tobytes()
        if "$sparse" in node:
            try:
                shape = tuple(int(s) for s in node["shape"])
                return sp.csr_matrix((self.ref(node["data"]), self.ref(node["indices"]), self.ref(node["indptr"])),
                                     shape=shape)
            except (KeyError, TypeError, ValueError) as exc:
                raise ProtocolError(f"bad sparse matrix: {exc}") from None
        if "$dc" in node:
            cls = DATACLASSES.get(node["$dc"]) if isinstance(node["$dc"], str) else None
            fields = node.get("f")
            if cls is None or not isinstance(fields, dict):
                raise ProtocolError(f"type {node['$dc']!r} may not cross the sandbox boundary")
            known = {f.name for f in dataclasses.fields(cls)}
            if not set(fields) <= known:
                raise ProtocolError(f"{cls.__name__} has no fields {sorted(set(fields) - known)}")
            try:
                return cls(**{k: self.decode(v, depth + 1) for k, v in fields.items()})
            except TypeError as exc:
                raise ProtocolError(f"bad {cls.__name__}: {exc}") from None
        return {(k[1:] if k.startswith("$$") else k): self.decode(v, depth + 1) for k, v in node.items()}


def _list(node: Any) -> list[Any]:
    if not isinstance(node, list):
        raise ProtocolError("tuple tag must hold a list")
    return node


# --------------------------------------------------------------------------- blocking I/O (the child side)


def write(stream: BinaryIO, message: Any) -> None:
    stream.write(dumps(message))
    stream.flush()


def read(stream: BinaryIO, limits: WireLimits = WireLimits()) -> Any:
    """One message from a blocking stream; ``EOFError`` at a clean end."""
    prefix = _exactly(stream, PREFIX_BYTES, allow_eof=True)
    header_len, payload_len = frame_lengths(prefix, limits)
    return loads(_exactly(stream, header_len), _exactly(stream, payload_len), limits)


def _exactly(stream: BinaryIO, n: int, allow_eof: bool = False) -> bytes:
    buf = io.BytesIO()
    while buf.tell() < n:
        chunk = stream.read(n - buf.tell())
        if not chunk:
            if allow_eof and buf.tell() == 0:
                raise EOFError
            raise ProtocolError("stream ended inside a frame")
        buf.write(chunk)
    return buf.getvalue()
