"""The rule-based Central Agent on a corpus of descriptions written as users write them.

Every benchmark is phrased three ways, with negations ("no input limits"), synonyms
("actuator range", a bound written as a range), number words, hyphens and descriptions of
one's own model or of nothing at all. Each entry names what the rules of
``aurora_flow_plugins.llm_backends.rule_based`` decide for it: the system (None: no
registered system matches, which ``design`` reports as bad input), then ROM method,
controller, excitation and whether the problem is constrained. The score is printed; the goal
is every entry.
"""

from __future__ import annotations

import pytest

from aurora_flow.design import design
from aurora_flow.errors import UsageError

BT, POD, DEIM, SINDY, DMDC = "balanced_truncation", "pod_galerkin", "pod_deim", "sindy", "dmdc"
LQR, MPC, NMPC = "lqr", "linear_mpc", "nonlinear_mpc"

#: description → (system, rom, controller, excitation, constrained)
CORPUS: list[tuple[str, tuple[str | None, str, str, str, bool] | None]] = [
    # CD player
    ("Radial tracking of a CD player's swing arm.", ("cdplayer", BT, LQR, "impulse", False)),
    ("cd-player servo: track a unit step on both outputs, no input limits to respect", ("cdplayer", BT, LQR, "impulse", False)),
    ("Compact disc lens actuator; the inputs saturate, so constraints must be respected",
     ("cdplayer", BT, MPC, "impulse", True)),
    ("CD player pickup arm, two inputs and two outputs, robust to ±20 % changes of mass and damping",
     ("cdplayer", BT, LQR, "impulse", False)),  # a relative variation, not an input bound
    ("cd player arm with inputs limited to ±2, robust to +/- 10% mass", ("cdplayer", BT, MPC, "impulse", True)),
    # building
    ("Vibration suppression of the Los Angeles hospital building.", ("building", BT, LQR, "impulse", False)),
    ("Reduce the floor vibrations of a building under an earthquake, without saturation.",
     ("building", BT, LQR, "impulse", False)),
    ("building model, actuator range between -1 and 1", ("building", BT, MPC, "impulse", True)),
    # ISS 1R
    ("Attitude control of ISS component 1R.", ("iss1r", BT, LQR, "impulse", False)),
    ("iss-1r structural model: damp the flexible modes; we are not worried about actuator limits",
     ("iss1r", BT, LQR, "impulse", False)),
    ("space station 1R with hard limits on the three inputs", ("iss1r", BT, MPC, "impulse", True)),
    # ISS 12A
    ("Attitude-rate tracking for the ISS 12A module.", ("iss12a", BT, LQR, "impulse", False)),
    ("iss12a, 1412 states, three inputs and three outputs", ("iss12a", BT, LQR, "impulse", False)),
    ("ISS component 12A; input bounds |u| <= 1 apply", ("iss12a", BT, MPC, "impulse", True)),
    # steel profile
    ("Cooling of steel profiles: regulate six temperatures with seven nozzles.",
     ("steel_profile", POD, LQR, "prbs", False)),
    ("steel rail-profile cooling, 2-D heat conduction, 7 inputs", ("steel_profile", POD, LQR, "prbs", False)),
    ("Rail profile cooling where the nozzle flow is bounded: the inputs must stay within their range",
     ("steel_profile", POD, MPC, "prbs", True)),
    ("steel profile where the nozzle input limits apply", ("steel_profile", POD, MPC, "prbs", True)),  # "nozzle" ≠ "no"
    # heat plate
    ("Thermal regulation of a 2-D heat plate with four heaters.", ("heat2d", POD, LQR, "prbs", False)),
    ("a heated plate, four heaters, heater power must not exceed 3", ("heat2d", POD, MPC, "prbs", True)),
    ("2d heat conduction on a plate with heaters and sensors, no constraints", ("heat2d", POD, LQR, "prbs", False)),
    # mass-spring-damper chain
    ("Position tracking of a mass-spring-damper chain.", ("msd_chain", BT, LQR, "impulse", False)),
    ("an unconstrained spring-mass chain with ten masses", ("msd_chain", BT, LQR, "impulse", False)),
    ("mass spring damper chain, force limits of ±5 N on the driven mass", ("msd_chain", BT, MPC, "impulse", True)),
    # Burgers
    ("Control the nonlinear 1-D Burgers equation with four actuators.", ("burgers", DEIM, NMPC, "multisine", False)),
    ("burgers flow, viscous, nonlinear PDE, actuators saturate at 1", ("burgers", DEIM, NMPC, "multisine", True)),
    ("Track a profile in the Burgers equation; no input limits.", ("burgers", DEIM, NMPC, "multisine", False)),
    # robots
    ("Joint tracking on the Franka Panda arm.", ("panda", SINDY, NMPC, "prbs", False)),
    ("panda manipulator, seven actuators, torque limits apply", ("panda", SINDY, NMPC, "prbs", True)),
    ("Franka Panda without torque limits, joint-space trajectories", ("panda", SINDY, NMPC, "prbs", False)),
    ("TIAGo mobile manipulator, arm tracking", ("tiago", SINDY, NMPC, "prbs", False)),
    ("tiago robot with its base free and actuator limits", ("tiago", SINDY, NMPC, "prbs", True)),
    ("A TIAGo arm: move the joints, ignoring saturation", ("tiago", SINDY, NMPC, "prbs", False)),
    ("quadrotor carrying a payload on a cord: hover and fly to waypoints", ("quadrotor", SINDY, NMPC, "prbs", False)),
    ("quadrotor, four rotors with thrust limits", ("quadrotor", SINDY, NMPC, "prbs", True)),
    ("Koopman model of the quadrotor from measured data only", ("quadrotor", DMDC, NMPC, "multisine", False)),
    # DMD / Koopman on linear systems
    ("Black-box model of the building from data only, then LQR", ("building", DMDC, LQR, "multisine", False)),
    ("DMD of the CD player", ("cdplayer", DMDC, LQR, "multisine", False)),
    # typos
    ("Radial tracking of a cd pleyer", ("cdplayer", BT, LQR, "impulse", False)),
    ("suppress the vibrations of the hospital buildng", ("building", BT, LQR, "impulse", False)),
    ("joint tracking of the franka pnda arm", ("panda", SINDY, NMPC, "prbs", False)),
    # own models and nonsense
    ("A blue teapot singing in the rain.", None),
    ("My own plant: 30 states, 2 inputs, 2 outputs, in a .mat file.", None),
    ("Control my robot vacuum cleaner.", None),
    ("Regulate the temperature of my greenhouse without any limits.", None),
    ("", None),
]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple | None]:
    cache = tmp_path_factory.mktemp("corpus-cache")
    found: dict[str, tuple | None] = {}
    for description, _ in CORPUS:
        try:
            result = design(description, cache_dir=cache)
        except UsageError:
            found[description] = None
            continue
        c, p = result.choice, result.profile
        found[description] = (p.system, c.rom_method, c.controller, c.excitation, p.constrained)
    return found


def test_the_corpus_score_is_complete(outcomes):
    wrong = {d: (outcomes[d], expected) for d, expected in CORPUS if outcomes[d] != expected}
    score = 1 - len(wrong) / len(CORPUS)
    print(f"\nrule-based Central Agent corpus: {len(CORPUS) - len(wrong)}/{len(CORPUS)} = {100 * score:.0f} %")
    assert len(CORPUS) >= 40
    assert not wrong, "\n".join(f"{d!r}: got {got}, expected {exp}" for d, (got, exp) in wrong.items())


def test_stated_numbers_win_where_the_system_can_realize_them(tmp_path):
    """A plate is built with as many heaters as the description asks for; a chain with its N."""
    result = design("Thermal regulation of a heat plate with seven heaters.", cache_dir=tmp_path)
    assert result.profile.system == "heat2d" and result.profile.n_inputs == 7
    assert len(result.pipeline.params[("system",)].heaters) == 7
    assert any(n.startswith("the description's numbers win over heat2d's defaults") for n in result.notes)
    chain = design("mass spring damper chain with 40 states and 2 inputs", cache_dir=tmp_path)
    assert (chain.profile.n_states, chain.profile.n_inputs) == (40, 2)


def test_stated_numbers_a_fixed_benchmark_contradicts_rule_it_out(tmp_path, benchmark_dir):
    with pytest.raises(UsageError, match="you said m = 3; cdplayer has m = 2: not chosen"):
        design("CD player tracking with 3 inputs", cache_dir=tmp_path, data_dir=str(benchmark_dir))
    with pytest.raises(UsageError, match="you said p = 5; heat2d has p = 4: not chosen"):
        design("a heat plate with seven heaters and five sensors", cache_dir=tmp_path)


def test_with_system_named_the_text_numbers_still_count(tmp_path, benchmark_dir):
    kept = design("CD player tracking with 3 inputs", system="cdplayer", cache_dir=tmp_path,
                  data_dir=str(benchmark_dir))
    assert kept.profile.system == "cdplayer" and kept.profile.n_inputs == 2
    assert "you said m = 3; cdplayer has m = 2 (the model's value is used)" in kept.notes
    fitted = design("a plate with seven heaters", system="heat2d", cache_dir=tmp_path)
    assert fitted.profile.n_inputs == 7 and len(fitted.pipeline.params[("system",)].heaters) == 7
