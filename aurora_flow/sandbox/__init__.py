"""Run untrusted (LLM-generated) Python in an isolated, limited process tree — never in the caller's.

- :mod:`~aurora_flow.sandbox.isolation`: bubblewrap namespaces and filesystem (or a weak
  fallback the user must accept);
- :mod:`~aurora_flow.sandbox.limits`: CPU, memory, processes, disk and output for the whole tree;
- :mod:`~aurora_flow.sandbox.process`: start, supervise, talk to and end one child;
- :mod:`~aurora_flow.sandbox.wire`: the frames and the value codec that cross the boundary;
- :mod:`~aurora_flow.sandbox.worker`: the child side that hosts a generated plugin;
- :mod:`~aurora_flow.sandbox.guard`: an audit hook, an early warning for honest mistakes only.
"""

from aurora_flow.sandbox.isolation import Isolation, SandboxUnavailable, resolve
from aurora_flow.sandbox.limits import Limits
from aurora_flow.sandbox.process import SandboxedProcess, SandboxError, SandboxResult, run_python

__all__ = ["Isolation", "Limits", "SandboxError", "SandboxResult", "SandboxUnavailable", "SandboxedProcess",
           "resolve", "run_python"]
