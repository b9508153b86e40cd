"""The wire format: contract artifacts cross exactly; anything else, or anything too big or too
deep, is a ProtocolError — and a child that answers out of protocol is killed and reported."""

import json
import struct

import numpy as np
import pytest
import scipy.sparse as sp

from aurora_flow import contracts
from aurora_flow.sandbox import Limits, SandboxedProcess, SandboxError, wire
from aurora_flow.sandbox.process import python_argv
from aurora_flow.testing import tiny_dataset, tiny_system


def _roundtrip(obj, limits=wire.WireLimits()):
    frame = wire.dumps(obj)
    h, p = wire.frame_lengths(frame[:wire.PREFIX_BYTES], limits)
    return wire.loads(frame[wire.PREFIX_BYTES:wire.PREFIX_BYTES + h], frame[wire.PREFIX_BYTES + h:], limits)


def test_contract_artifacts_cross_exactly():
    system = tiny_system(n=12, m=2)
    data = tiny_dataset(system, n_steps=20)
    message = {"system": system, "data": data, "t": (1, 2.5, float("nan"), float("-inf")), "$odd": "key",
               "bytes": b"\x00\x01", "sparse": sp.random(5, 4, density=0.5, format="coo", random_state=0)}
    back = _roundtrip(message)
    assert isinstance(back["system"], contracts.LinearSystem) and isinstance(back["data"], contracts.Dataset)
    assert (back["system"].A != system.A).nnz == 0 and np.array_equal(back["data"].train.X, data.train.X)
    assert back["system"].metadata == system.metadata and back["data"].checks == data.checks
    assert back["t"][:2] == (1, 2.5) and np.isnan(back["t"][2]) and back["t"][3] == float("-inf")
    assert back["$odd"] == "key" and back["bytes"] == b"\x00\x01"
    assert np.array_equal(back["sparse"].toarray(), message["sparse"].toarray())


@pytest.mark.parametrize("obj", [object(), np.array([object()], dtype=object), {1: "int key"}])
def test_values_outside_the_contract_do_not_cross(obj):
    with pytest.raises(TypeError):
        wire.dumps(obj)


def _frame(body, arrays=(), payload=b""):
    header = json.dumps({"body": body, "arrays": list(arrays)}).encode()
    return header, payload


@pytest.mark.parametrize("header, payload, match", [
    (*_frame({"$dc": "Popen", "f": {}}), "may not cross"),
    (*_frame({"$dc": "LinearROM", "f": {"__class__": 1}}), "has no fields"),
    (*_frame({"$a": 0}, [{"dtype": "|O", "shape": [1], "offset": 0, "nbytes": 8}], b"\0" * 8), "not allowed"),
    (*_frame({"$a": 0}, [{"dtype": "<f8", "shape": [4], "offset": 0, "nbytes": 32}], b"\0" * 8), "out of bounds"),
    (*_frame({"$a": 3}), "bad array reference"),
    (b"[" * 100_000 + b"]" * 100_000, b"", "unreadable header|too deep|must be"),
    (*_frame(json.loads("[" * 70 + "1" + "]" * 70)), "too deep"),
])
def test_hostile_frames_are_protocol_errors(header, payload, match):
    with pytest.raises(wire.ProtocolError, match=match):
        wire.loads(header, payload)


def test_oversized_frames_are_refused_before_reading():
    prefix = wire.MAGIC + struct.pack("<QQ", 10, 2**40)
    with pytest.raises(wire.ProtocolError, match="payload"):
        wire.frame_lengths(prefix, wire.WireLimits())


CHILD = ("import os\nfd = int(os.environ['AURORA_SANDBOX_ANSWER_FD'])\nimport sys\nsys.stdin.buffer.read(1)\n"
         "os.write(fd, {answer})\nimport time\ntime.sleep(30)\n")


@pytest.mark.usefixtures("bwrap")
@pytest.mark.parametrize("answer, reason", [
    ("b'AUW1' + (10).to_bytes(8, 'little') + (2**40).to_bytes(8, 'little')", "payload of"),
    ("b'GARBAGE-GARBAGE-GARBAGE'", "bad magic"),
])
def test_a_child_answering_out_of_protocol_is_killed_and_named(answer, reason):
    proc = SandboxedProcess(python_argv(CHILD.format(answer=answer)), Limits(wall_seconds=20), channel=True)
    with pytest.raises(SandboxError, match=reason):
        proc.request({"op": "anything"})
    result = proc.close()
    assert result.limit.startswith("protocol") and result.seconds < 15
