"""Wire messages: round trips, and every kind of bad payload rejected with a distinct reason."""

from __future__ import annotations

import json
import math

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas import (
    MAX_PAYLOAD,
    AlphaSelected,
    ChangeCommand,
    Decision,
    NodeStatus,
    ParamEstimate,
    State,
    TrueParams,
    WireError,
    decode,
    encode,
    write_json_schemas,
)

GOOD = [
    State(run="r1", episode=2, step=7, env="cartpole", observation=[0.0, 0.1, -0.2, 0.3], reward=1.0,
          terminated=False, truncated=False, wall_time=1.5),
    TrueParams(run="r1", env="frozenlake", params={"map": ["SHF", "FFF", "HFG"], "slip": [0.5, 0.25, 0.25]},
               version=3, wall_time=2.0),
    ParamEstimate(run="r1", env="cartpole", params={"gravity": 20.3}, sigma={"gravity": 1.0},
                  source="noise-model", seq=4, wall_time=2.0),
    Decision(run="r1", episode=0, step=5, action=1, alpha=0.25, q_values=[1.0, 2.0], g_values=[0.5, None],
             iterations=120, decision_ms=3.2, deadline_met=True, params_version=2),
    ChangeCommand(run="r1", env="cliffwalking", set={"p": "0.2"}, seq=1),
    AlphaSelected(run="r1", alpha=0.5, scores={"0.0": 1.0, "0.5": 2.0}, sweep_ms=900.0, iterations_per_decision=25,
                  params_version=2),
    NodeStatus(run="r1", node="agent", received=10, rejected={"decode": 2}, decisions=8),
]


@pytest.mark.parametrize("msg", GOOD, ids=lambda m: m.kind)
def test_round_trip(msg) -> None:
    assert decode(type(msg), encode(msg)) == msg


def _raw(msg, **changes) -> bytes:
    d = msg.model_dump(mode="json")
    d.update(changes)
    return msgpack.packb(d)


STATE = GOOD[0]
EST = GOOD[2]


@pytest.mark.parametrize(
    ("cls", "payload", "reason"),
    [
        (State, b"", "empty"),
        (State, b"\xc1\xff\x00garbage", "decode"),
        (State, encode(STATE)[:-5], "decode"),
        (State, msgpack.packb([1, 2, 3]), "not-a-map"),
        (State, b"x" * (MAX_PAYLOAD + 1), "oversized"),
        (State, _raw(STATE, schema_version=2), "schema-version"),
        (State, _raw(STATE, kind="decision"), "wrong-kind"),
        (State, _raw(STATE, step="7"), "validation"),
        (State, _raw(STATE, extra_field=1), "validation"),
        (State, _raw(STATE, reward=math.nan), "validation"),
        (State, _raw(STATE, reward=math.inf), "validation"),
        (State, _raw(STATE, env="pong"), "validation"),
        (State, _raw(STATE, step=-1), "validation"),
        (ParamEstimate, _raw(EST, params={"gravity": -9.8}), "validation"),
        (ParamEstimate, _raw(EST, params={"masspole": 1e308}), "validation"),
        (ParamEstimate, _raw(EST, env="frozenlake", params={"slip": [1.2, -0.1, -0.1]}), "validation"),
        (ParamEstimate, _raw(EST, env="frozenlake", params={"slip": [0.5, 0.3, 0.3]}), "validation"),
        (ChangeCommand, _raw(GOOD[4], set={"p": "1.5"}), "validation"),
        (ChangeCommand, _raw(GOOD[4], set={"wind": "3"}), "validation"),
        (ChangeCommand, _raw(GOOD[4], set={}), "validation"),
    ],
)
def test_bad_payloads_have_a_reason(cls, payload: bytes, reason: str) -> None:
    with pytest.raises(WireError) as e:
        decode(cls, payload)
    assert e.value.reason == reason


def test_missing_field_is_a_validation_error() -> None:
    d = STATE.model_dump(mode="json")
    del d["observation"]
    with pytest.raises(WireError, match="observation") as e:
        decode(State, msgpack.packb(d))
    assert e.value.reason == "validation"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_never_crash(data: bytes) -> None:
    try:
        decode(State, data)
    except WireError:
        pass


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4), max_leaves=12)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(list(State.model_fields)), json_values, max_size=12))
@pytest.mark.slow
def test_arbitrary_maps_are_rejected_or_valid(d: dict) -> None:
    d = {**d, "schema_version": 1, "kind": "state"}
    try:
        msg = decode(State, msgpack.packb(d))
    except WireError as e:
        assert e.reason in ("validation", "decode")
    else:
        assert all(math.isfinite(x) for x in msg.observation)


def test_json_schemas_written(tmp_path) -> None:
    paths = write_json_schemas(str(tmp_path))
    assert len(paths) == 7
    for p in paths:
        schema = json.loads(open(p).read())
        assert schema["type"] == "object" and "schema_version" in schema["properties"]
