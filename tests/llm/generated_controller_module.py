from typing import ClassVar

from aurora_flow.contracts import PluginParams
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams


class GeneratedLQR(LQR):
    name: ClassVar[str] = "my_lqr"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = LQRParams
    description: ClassVar[str] = "LQR with integral action and a Kalman filter (generated)"


@hookimpl
def aurora_controllers():
    return [GeneratedLQR()]
