"""The Central Agent's structured questions, as pydantic models (part of the ``llm_backend`` contract).

An LLM backend answers them with JSON validated by these models (invalid replies get bounded
repair retries, :func:`aurora_flow.llm.json_with_repair`); the ``rule_based`` backend answers
them from the same facts without text. :func:`design_choice_model` narrows the plugin names to
the registered ones, so a reply naming an unknown plugin is a validation error the LLM repairs.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SystemProfile(_Strict):
    """What the Central Agent extracts from a problem description (paper Sec. 3.1)."""

    system: str | None = Field(default=None, description="registered system plugin this describes, if any")
    system_params: dict[str, Any] = Field(default_factory=dict, description="params for that system plugin")
    origin: Literal["ODE", "PDE"] = "ODE"
    linear: bool = True
    n_states: int | None = Field(default=None, ge=1)
    n_inputs: int | None = Field(default=None, ge=1)
    n_outputs: int | None = Field(default=None, ge=1)
    dominant_time_constant: float | None = Field(default=None, gt=0, description="seconds")
    fastest_time_constant: float | None = Field(default=None, gt=0, description="seconds")
    constrained: bool = Field(default=False, description="explicit input/state constraints must be respected")
    constraints: list[str] = Field(default_factory=list)
    objective: str = "regulation"
    input_output: bool = Field(default=False, description="an input-output (transfer) problem")
    energy_dominant: bool = Field(default=False, description="dynamics dominated by few energetic spatial modes")
    koopman_linearizable: bool = Field(default=False, description="data-driven, Koopman-linearizable dynamics")
    evidence: list[str] = Field(default_factory=list, description="phrases or facts each finding rests on")


class DesignChoice(_Strict):
    """The Central Agent's selection: ROM method, controller and excitation, each with a rationale."""

    rom_method: str
    rom_params: dict[str, Any] = Field(default_factory=dict)
    rom_rationale: str
    controller: str
    controller_params: dict[str, Any] = Field(default_factory=dict)
    controller_rationale: str
    excitation: str
    excitation_params: dict[str, Any] = Field(default_factory=dict)
    excitation_rationale: str


class SingleAgentDesign(_Strict):
    """Ablation A (single agent): profile and choice in one monolithic reply."""

    profile: SystemProfile
    choice: DesignChoice


class ChoiceReply(_Strict):
    """Answer to one open choice (``plugin: auto``)."""

    choice: str
    rationale: str


def _names(names: list[str]) -> Any:
    return Literal[tuple(names)] if names else str  # type: ignore[valid-type]


def design_choice_model(rom_methods: list[str], controllers: list[str], excitations: list[str]) -> type[DesignChoice]:
    """A :class:`DesignChoice` whose plugin fields only accept the registered names."""
    return create_model(  # type: ignore[call-overload]
        "DesignChoice",
        __base__=DesignChoice,
        rom_method=(_names(rom_methods), ...),
        controller=(_names(controllers), ...),
        excitation=(_names(excitations), ...),
    )


def choice_reply_model(options: list[str]) -> type[ChoiceReply]:
    return create_model("ChoiceReply", __base__=ChoiceReply, choice=(_names(options), ...))  # type: ignore[call-overload]


def single_agent_model(choice_model: type[DesignChoice]) -> type[SingleAgentDesign]:
    return create_model("SingleAgentDesign", __base__=SingleAgentDesign,  # type: ignore[call-overload]
                        choice=(choice_model, ...))
