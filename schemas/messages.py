"""pydantic v2 models of every message on the wire.

Every message carries ``schema_version`` and a ``kind`` tag; floats must be finite; unknown fields
are rejected; ints, bools and strings are strict (``"3"`` is not an int). Params dicts are validated
by the process's :class:`~schemas.params.ParamsValidator` (the nodes': the environment registry), so
an out-of-range value (negative gravity, slip > 1, a pole mass of 1e308) is rejected naming the field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from schemas.params import check_env, check_params, check_sets

SCHEMA_VERSION = 1

#: An environment's registered name; which names exist is up to the registry of the decoding process.
EnvName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_\-]+$"), AfterValidator(check_env)]
Run = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_\-]+$")]
Count = Annotated[int, Field(ge=0, le=2**62)]
Prob = Annotated[float, Field(ge=0.0, le=1.0)]


class Message(BaseModel):
    """Base of all messages: strict, closed, finite, versioned."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)

    schema_version: Literal[1] = SCHEMA_VERSION


def _check_params(env: str, params: dict[str, Any]) -> None:
    try:
        check_params(env, params)
    except ValueError as e:
        raise ValueError(f"params.{e}") from None


class State(Message):
    """A world state, published by the simulator every step (``pamcts/<run>/sim/state``)."""

    kind: Literal["state"] = "state"
    run: Run
    episode: Count
    step: Annotated[int, Field(ge=0, le=1_000_000)]
    env: EnvName
    observation: Annotated[list[float], Field(min_length=1, max_length=64)]
    action: Annotated[int, Field(ge=0, le=63)] | None = None  # the action that led here (None after reset)
    params_version: Count = 0  # version of the true params in force
    reward: float
    terminated: bool
    truncated: bool
    wall_time: float


class TrueParams(Message):
    """The world's true parameters, published on every change (``pamcts/<run>/sim/params``)."""

    kind: Literal["true_params"] = "true_params"
    run: Run
    env: EnvName
    params: dict[str, Any]
    version: Count
    wall_time: float

    @model_validator(mode="after")
    def _valid(self) -> TrueParams:
        _check_params(self.env, self.params)
        return self


class ParamEstimate(Message):
    """The change detector's estimate of the current parameters (``pamcts/<run>/detector/estimate``)."""

    kind: Literal["param_estimate"] = "param_estimate"
    run: Run
    env: EnvName
    params: dict[str, Any]
    sigma: dict[str, Annotated[float, Field(ge=0.0)]] = Field(default_factory=dict)
    source: Literal["noise-model", "transition-estimate"]
    seq: Count
    wall_time: float

    @model_validator(mode="after")
    def _valid(self) -> ParamEstimate:
        _check_params(self.env, self.params)
        return self


class Decision(Message):
    """The agent's decision for one step (``pamcts/<run>/agent/decision``)."""

    kind: Literal["decision"] = "decision"
    run: Run
    episode: Count
    step: Annotated[int, Field(ge=0, le=1_000_000)]
    action: Annotated[int, Field(ge=0, le=63)]
    alpha: Prob
    q_values: Annotated[list[float], Field(max_length=64)] | None = None
    g_values: Annotated[list[float | None], Field(max_length=64)]  # None: action not visited
    iterations: Count
    decision_ms: Annotated[float, Field(ge=0.0)]
    deadline_met: bool
    params_version: Count


class ChangeCommand(Message):
    """A change to inject into the world at the next step boundary (``pamcts/<run>/control/change``).

    ``set`` holds ``--set``-style strings (``{"gravity": "50"}``, ``{"p": "19/30"}``).
    """

    kind: Literal["change"] = "change"
    run: Run
    env: EnvName
    set: dict[str, Annotated[str, Field(max_length=256)]]
    seq: Count

    @field_validator("set")
    @classmethod
    def _nonempty(cls, v: dict[str, str]) -> dict[str, str]:
        if not v:
            raise ValueError("set: at least one KEY=VALUE")
        return v

    @model_validator(mode="after")
    def _valid(self) -> ChangeCommand:
        try:
            check_sets(self.env, self.set)
        except ValueError as e:
            raise ValueError(f"set.{e}") from None
        return self


class AlphaSelected(Message):
    """The result of an α sweep (``pamcts/<run>/agent/alpha``)."""

    kind: Literal["alpha_selected"] = "alpha_selected"
    run: Run
    alpha: Prob
    scores: dict[str, float]  # str(α) -> mean return
    sweep_ms: Annotated[float, Field(ge=0.0)]
    iterations_per_decision: Count
    params_version: Count


class NodeStatus(Message):
    """Counters of one node, answered by its status queryable (``pamcts/<run>/<node>/status``)."""

    kind: Literal["node_status"] = "node_status"
    run: Run
    node: Literal["simulator", "detector", "agent"]
    received: Count = 0
    rejected: dict[str, Count] = Field(default_factory=dict)  # reason -> count
    decisions: Count = 0
    deadline_misses: Count = 0
    overruns: Count = 0  # simulator: ticks it was itself too late for (its schedule re-anchored, no miss counted)
    params: dict[str, Any] | None = None
    params_version: Count = 0
    alpha: Prob | None = None


MESSAGES: dict[str, type[Message]] = {
    "state": State,
    "true_params": TrueParams,
    "param_estimate": ParamEstimate,
    "decision": Decision,
    "change": ChangeCommand,
    "alpha_selected": AlphaSelected,
    "node_status": NodeStatus,
}
