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
#: Most numbers a State's snapshot may hold (9 KiB of msgpack floats: well inside the 64 KiB payload limit).
MAX_SNAPSHOT = 1024

_RUN = "the run name: the <run> chunk of every key expression pamcts/<run>/…"
_ENV = "the registered environment name (as the nodes' --env)"
_PARAMS = "the to_dict() form of the environment's params (typed per environment in the written schemas)"


class Message(BaseModel):
    """Base of all messages: strict, closed, finite, versioned."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)

    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="wire contract version; a node refuses "
                                                                 "any other")


def _check_params(env: str, params: dict[str, Any]) -> None:
    try:
        check_params(env, params)
    except ValueError as e:
        raise ValueError(f"params.{e}") from None


#: An action on the wire: a discrete action's index, or a box action's floats (one a dimension).
Action = Annotated[int, Field(ge=0, le=63)] | Annotated[list[float], Field(min_length=1, max_length=64)]


class State(Message):
    """A world state, published by the simulator every step (``pamcts/<run>/sim/state``)."""

    kind: Literal["state"] = Field("state", description="message tag")
    run: Run = Field(description=_RUN)
    episode: Count = Field(description="episode number, from 0 at the simulator's start")
    step: Annotated[int, Field(ge=0, le=1_000_000)] = Field(description="step within the episode (0 after a reset)")
    max_steps: Annotated[int, Field(ge=1, le=1_000_000)] | None = Field(
        None, description="the episode's step limit: the world cuts the episode there, and the agent plans for the "
                          "steps left (null: the environment's own limit)")
    env: EnvName = Field(description=_ENV)
    observation: Annotated[list[float], Field(min_length=1, max_length=64)] = Field(
        description="the world's wire observation (the model's state vector; a tabular env: one cell index)")
    action: Action | None = Field(
        None, description="the action that led here (null after a reset): an index, or a box action's floats")
    snapshot: Annotated[list[float], Field(min_length=1, max_length=MAX_SNAPSHOT)] | None = Field(
        None, description="the world's full planning state as numbers, for an environment whose observation "
                          "does not determine it (LunarLander: bodies, solver state, terrain, wind phase; the "
                          "layout is the environment's); null otherwise")
    params_version: Count = Field(0, description="version of the true params in force (0: the start params)")
    late: bool = Field(False, description="no decision for the previous step arrived in time: action is the "
                                          "simulator's fallback")
    reward: float = Field(description="reward of the transition into this state")
    terminated: bool = Field(description="the episode ended in a terminal state")
    truncated: bool = Field(description="the episode was cut at its step limit")
    wall_time: float = Field(description="the publisher's wall clock, seconds since the Unix epoch")

    @model_validator(mode="after")
    def _within_limit(self) -> State:
        if self.max_steps is not None and self.step > self.max_steps:
            raise ValueError(f"step {self.step} is beyond the episode's max_steps {self.max_steps}")
        return self


class TrueParams(Message):
    """The world's true parameters, published on every change (``pamcts/<run>/sim/params``)."""

    kind: Literal["true_params"] = Field("true_params", description="message tag")
    run: Run = Field(description=_RUN)
    env: EnvName = Field(description=_ENV)
    params: dict[str, Any] = Field(description=_PARAMS)
    version: Count = Field(description="params version: 0 at start, then the seq of the change applied")
    wall_time: float = Field(description="the publisher's wall clock, seconds since the Unix epoch")

    @model_validator(mode="after")
    def _valid(self) -> TrueParams:
        _check_params(self.env, self.params)
        return self


class ParamEstimate(Message):
    """The change detector's estimate of the current parameters (``pamcts/<run>/detector/estimate``)."""

    kind: Literal["param_estimate"] = Field("param_estimate", description="message tag")
    run: Run = Field(description=_RUN)
    env: EnvName = Field(description=_ENV)
    params: dict[str, Any] = Field(description=_PARAMS)
    sigma: dict[str, Annotated[float, Field(ge=0.0)]] = Field(
        default_factory=dict, description="standard deviation per estimated parameter key")
    source: Literal["noise-model", "transition-estimate", "drift-estimate"] = Field(
        description="noise-model: true params + N(0, σ) (the paper's); transition-estimate: fitted from "
                    "observed transitions"
                    "; drift-estimate: parameters that drift, tracked after every transition")
    seq: Count = Field(description="sequence number, increasing (older or equal ones are ignored)")
    true_version: Count | None = Field(
        None, description="the version of the simulator's true params this estimate follows (the TrueParams it was "
                          "made from in noise mode; the latest one the detector had seen otherwise); null: none seen")
    wall_time: float = Field(description="the publisher's wall clock, seconds since the Unix epoch")

    @property
    def version(self) -> int:
        """The params version this estimate names, the one the agent's messages and status carry: the simulator's
        (``true_version``), or the estimate's own ``seq`` where it follows none."""
        return self.seq if self.true_version is None else self.true_version

    @model_validator(mode="after")
    def _valid(self) -> ParamEstimate:
        _check_params(self.env, self.params)
        return self


class Decision(Message):
    """The agent's decision for one step (``pamcts/<run>/agent/decision``)."""

    kind: Literal["decision"] = Field("decision", description="message tag")
    run: Run = Field(description=_RUN)
    episode: Count = Field(description="episode number, from 0 at the simulator's start")
    step: Annotated[int, Field(ge=0, le=1_000_000)] = Field(description="step within the episode (0 after a reset)")
    action: Action = Field(description="the chosen action: an index, or for an environment with a box action its "
                                       "floats, one a dimension")
    alpha: Prob = Field(description="PA-MCTS weight of the stale Q (0: plain MCTS, 1: greedy on the Q)")
    q_values: Annotated[list[float], Field(max_length=64)] | None = Field(
        None, description="the stale Q per action (null: not available; a box action: of the chosen action alone)")
    g_values: Annotated[list[float | None], Field(max_length=64)] = Field(
        description="the search's mean return per action (null: action not visited; a box action: of the chosen "
                    "action alone, empty where no search ran)")
    iterations: Count = Field(description="search iterations done within the budget")
    decision_ms: Annotated[float, Field(ge=0.0)] = Field(description="time the decision took, milliseconds")
    deadline_met: bool = Field(description="the decision came within the agent's budget")
    params_version: Count = Field(description="version of the params planned with (or swept for): the simulator's "
                                  "version of the true params the estimate was made for (an estimate tied to none: "
                                  "its seq)")
    estimate_seq: Count | None = Field(None, description="the seq of the estimate planned with (null: the start "
                                                         "params, no estimate yet)")


class ChangeCommand(Message):
    """A change to inject into the world at the next step boundary (``pamcts/<run>/control/change``).

    ``set`` holds ``--set``-style strings (``{"gravity": "50"}``, ``{"p": "19/30"}``).
    """

    kind: Literal["change"] = Field("change", description="message tag")
    run: Run = Field(description=_RUN)
    env: EnvName = Field(description=_ENV)
    set: dict[str, Annotated[str, Field(max_length=256)]] = Field(
        description="--set-style strings KEY -> VALUE (at least one; a key fixed for the run may not change)")
    seq: Count = Field(description="sequence number, increasing (older or equal ones are ignored)")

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

    kind: Literal["alpha_selected"] = Field("alpha_selected", description="message tag")
    run: Run = Field(description=_RUN)
    alpha: Prob = Field(description="PA-MCTS weight of the stale Q (0: plain MCTS, 1: greedy on the Q)")
    scores: dict[str, float] = Field(description="str(α) -> its score (mean or expected return) in the sweep")
    stderr: dict[str, Annotated[float, Field(ge=0.0)]] | None = Field(
        None, description="str(α) -> the standard error of its score (an α scored once has none; null: not sent)")
    episodes: dict[str, Count] | None = Field(
        None, description="str(α) -> episodes behind its score (scoring on the tables: searches a cell at most)")
    sweep_ms: Annotated[float, Field(ge=0.0)] = Field(description="from the change to the sweep's result, ms")
    iterations_per_decision: Count = Field(description="search iterations per decision in the sweep")
    params_version: Count = Field(description="version of the params planned with (or swept for): the simulator's "
                                  "version of the true params the estimate was made for (an estimate tied to none: "
                                  "its seq)")


class ChangeOutcome(BaseModel):
    """What the simulator did with one :class:`ChangeCommand` (``NodeStatus.last_change``)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)

    seq: Count = Field(description="the seq of the change command")
    applied: bool = Field(description="the change is in force (false: refused)")
    reason: Annotated[str, Field(max_length=1024)] | None = Field(
        None, description="why it was refused: the field, the value and what is accepted")


class VersionReturns(BaseModel):
    """The finished episodes of one params version, as the agent saw them (the version in force at an
    episode's end), and the agent's α and iterations while it planned with that version."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)

    episodes: Count = Field(description="episodes that ended under this version")
    mean_return: float | None = Field(description="their mean return (null: none yet)")
    stderr: float | None = Field(description="its standard error (null: fewer than two)")
    rolling_mean: float | None = Field(description="the mean return of the latest 20")
    alpha: Prob | None = Field(None, description="the α of the agent's latest decision planned with this version")
    mean_iterations: Annotated[float, Field(ge=0.0)] | None = Field(
        None, description="mean search iterations per decision planned with this version")


class NodeStatus(Message):
    """Counters of one node, answered by its status queryable (``pamcts/<run>/<node>/status``)."""

    kind: Literal["node_status"] = Field("node_status", description="message tag")
    run: Run = Field(description=_RUN)
    node: Literal["simulator", "detector", "agent"] = Field(description="which node answers")
    received: Count = Field(0, description="messages received")
    rejected: dict[str, Count] = Field(default_factory=dict, description="rejected messages: reason -> count")
    decisions: Count = Field(0, description="simulator: decisions applied; agent: decisions published")
    deadline_misses: Count = Field(0, description="decisions that came too late")
    overruns: Count = Field(0, description="simulator: ticks it was itself too late for (its schedule "
                                           "re-anchored, no miss counted)")
    params: dict[str, Any] | None = Field(None, description="the params in force (null: none yet); " + _PARAMS)
    params_version: Count = Field(0, description="version of the params in force: the simulator's (agent, detector: of "
                                  "the true params its latest estimate was made for)")
    estimate_seq: Count | None = Field(None, description="agent, detector: the seq of the latest estimate planned "
                                                         "with / published (null: none yet)")
    alpha: Prob | None = Field(None, description="agent: the α in force")
    period_ms: Annotated[float, Field(gt=0.0)] | None = Field(
        None, description="simulator: its tick period, ms (an agent's budget must be below it)")
    mode: Literal["realtime", "lockstep"] | None = Field(None, description="simulator: its stepping mode")
    last_change: ChangeOutcome | None = Field(
        None, description="simulator: the outcome of the latest change command it received")
    decision_ms_p50: Annotated[float, Field(ge=0.0)] | None = Field(
        None, description="agent: the median decision time of its last 1,000 decisions, ms")
    decision_ms_p99: Annotated[float, Field(ge=0.0)] | None = Field(
        None, description="agent: the 99th percentile decision time of its last 1,000 decisions, ms")
    returns_by_version: Annotated[dict[str, VersionReturns], Field(max_length=64)] | None = Field(
        None, description="agent: str(params version) -> the episode returns and the α and iterations under it")


MESSAGES: dict[str, type[Message]] = {
    "state": State,
    "true_params": TrueParams,
    "param_estimate": ParamEstimate,
    "decision": Decision,
    "change": ChangeCommand,
    "alpha_selected": AlphaSelected,
    "node_status": NodeStatus,
}
