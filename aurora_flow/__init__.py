"""aurora-flow: autonomous design of reduced-order models and controllers (AURORA).

The import is kept light (no numerics are loaded here) so ``aurora --help`` stays fast.
Python API: :mod:`aurora_flow.api` (``validate``, ``plan``, ``run``); pipeline models in
:mod:`aurora_flow.spec`; plugin contract in :mod:`aurora_flow.contracts` and
:mod:`aurora_flow.hookspecs`.
"""

__version__ = "0.1.0"
