"""The closed-loop speedup of a design's ROM: the designed loop stepped on the full model against
the same loop stepped on the ROM as its own plant (paper Table "Computational cost", "ROM
speedup").

The same policy tracks the first scenario's reference over ``steps`` samples twice, alternately
``repeat`` times:

* ``full_us``: the evaluation's closed loop on the full model (``runner.run``: the plant's own
  integrator, as the evaluation stage runs it);
* ``rom_us``: the loop on the ROM, r⁺ = rom.step(r, u), y = rom.output(r), from the projection
  of the same initial state, inputs clipped to the same limits;
* ``controller_us``: a fresh policy alone, fed the measurements the full loop saw.

Each figure is the minimum over the repeats of wall time / steps (the machine's noise removed
as ``timeit`` does); ``speedup`` = full / ROM, both including the controller's step (what a
simulation of the loop costs), and ``plant_speedup`` = (full − controller) / (ROM −
controller), the plant steps alone (None when the ROM's step is too cheap to time beside the
controller's). ``output_gap`` = max |y_full − y_rom| / max |y_full − ȳ|:
the ROM loop tracks the same way, so the two loops do comparable work.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from aurora_flow.stages import runner


def designed(outcome: Any) -> tuple[Any, Any, Any, dict[str, Any]]:
    """(system, rom, controller, first evaluation node's config) of an ``api.run`` outcome."""
    first = next(n for n in outcome.assembly.graph.nodes if n.startswith("evaluation["))
    config = outcome.assembly.graph.nodes[first]["node"].config
    artifact = {key: outcome.nodes[key].output.artifact for key in ("system", "rom", "control")}
    return artifact["system"], artifact["rom"], artifact["control"], config


def rom_loop(rom: Any, controller: Any, signals: runner.ScenarioSignals, steps: int) -> np.ndarray:
    """Outputs (steps, p) of the policy closed around the ROM as its own plant."""
    policy = controller.policy()
    x0 = runner.initial_state(signals.plant)
    r = np.asarray(rom.project(x0), dtype=float)
    y = np.asarray(rom.output(r), dtype=float)
    policy.reset(y, x0)
    Y = np.empty((steps, y.size))
    for k in range(steps):
        y = np.asarray(rom.output(r), dtype=float)
        Y[k] = y
        u = np.asarray(policy.step(y, signals.Y_ref[k], t=float(signals.t[k])), dtype=float)
        if signals.u_min is not None:
            u = np.minimum(np.maximum(u, signals.u_min), signals.u_max)
        r = np.asarray(rom.step(r, u), dtype=float)
    return Y


def loop_speedup(outcome: Any, steps: int = 4000, repeat: int = 3) -> dict[str, Any]:
    """The figures of the module docstring for the design of ``outcome`` (an ``api.run`` result)."""
    system, rom, controller, config = designed(outcome)
    signals = runner.scenario_signals(config, system, controller.sample_time, n_steps=steps)
    full_s, rom_s, ctrl_s = [], [], []
    for _ in range(repeat):
        start = time.perf_counter()
        result = runner.run(signals, controller.policy())
        full_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        Y_rom = rom_loop(rom, controller, signals, result.steps)
        rom_s.append(time.perf_counter() - start)
        policy = controller.policy()
        policy.reset(result.Y[0], runner.initial_state(signals.plant))
        start = time.perf_counter()
        for k in range(result.steps):
            policy.step(result.Y[k], signals.Y_ref[k], t=float(signals.t[k]))
        ctrl_s.append(time.perf_counter() - start)
    Y_full = result.Y[: result.steps]
    excursion = max(float(np.abs(Y_full - signals.offset).max()), 1e-300)
    full_us, rom_us, ctrl_us = (1e6 * min(s) / result.steps for s in (full_s, rom_s, ctrl_s))
    return {"scenario": signals.name, "steps": result.steps, "n_states": system.n,
            "rom_order": rom.order, "rom": getattr(rom, "method", type(rom).__name__),
            "controller": controller.name, "full_us": full_us, "rom_us": rom_us, "controller_us": ctrl_us,
            "speedup": full_us / rom_us, "plant_speedup": _plant_speedup(full_us, rom_us, ctrl_us),
            "output_gap": float(np.abs(Y_full - Y_rom).max()) / excursion}


def _plant_speedup(full_us: float, rom_us: float, ctrl_us: float) -> float | None:
    """(full − controller) / (ROM − controller); None when the ROM's own step is under 5 % of its
    loop's time, where the difference of two timings is noise, not a cost."""
    rom_plant = rom_us - ctrl_us
    return (full_us - ctrl_us) / rom_plant if rom_plant > 0.05 * rom_us else None
