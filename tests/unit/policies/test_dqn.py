"""The stale Double DQN: learning, determinism, checkpoints (weights_only, errors) and numpy inference."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from agent.envs import default_params
from agent.models import GAMMA
from agent.models.cartpole import CartPoleState
from agent.models.tabular import TabularState
from agent.policies import dqn
from agent.policies.checkpoints import (
    CheckpointError,
    checkpoint_paths,
    default_checkpoint,
    load_checkpoint,
    save_checkpoint,
    sha256_of,
)

# A tiny CartPole run: a few hundred steps, enough to exercise every part of the loop.
TINY = {"steps": 400, "learning_starts": 100, "eval_every": 400, "eval_episodes": 1, "target_every": 50}


@pytest.fixture(scope="module")
def tiny_cartpole() -> dqn.TrainResult:
    return dqn.train(dqn.default_config("cartpole", **TINY), seed=3)


@pytest.fixture()
def saved(tiny_cartpole: dqn.TrainResult, tmp_path: Path) -> Path:
    pt, _ = save_checkpoint(tmp_path / "cp", tiny_cartpole.state_dict, tiny_cartpole.meta)
    return pt


def _random_q(seed: int):
    rng = np.random.default_rng(seed)
    return lambda s: rng.random(4)


def test_training_beats_random_on_frozenlake() -> None:
    cfg = dqn.default_config(
        "frozenlake", steps=1_000, lr=3e-3, learning_starts=100, eps_fraction=0.5, target_every=50, eval_every=250
    )
    res = dqn.train(cfg, seed=1)
    assert res.meta["selection"]["history"][-1]["mean"] == 1.0  # the last network, not only the selected one
    q = dqn.StaleQ(res.state_dict, res.meta)
    trained = dqn.greedy_returns("frozenlake", q, 3, seed=0)
    random = dqn.greedy_returns("frozenlake", _random_q(0), 50, seed=0)
    assert trained.mean() == 1.0  # deterministic lake (p = 1): the greedy policy reaches the goal
    assert random.mean() < 0.5
    # Q lives on the search's scale: the start cell's best value is γ^3 (goal after 4 moves), roughly.
    assert abs(q(TabularState(0, 0)).max() - GAMMA**3) < 0.15


def test_same_seed_same_weights(tiny_cartpole: dqn.TrainResult) -> None:
    again = dqn.train(dqn.default_config("cartpole", **TINY), seed=3)
    other = dqn.train(dqn.default_config("cartpole", **TINY), seed=4)
    assert again.state_dict.keys() == tiny_cartpole.state_dict.keys()
    assert all(
        torch.equal(a, b) for a, b in zip(again.state_dict.values(), tiny_cartpole.state_dict.values(), strict=True)
    )
    assert not all(
        torch.equal(a, b) for a, b in zip(other.state_dict.values(), tiny_cartpole.state_dict.values(), strict=True)
    )


def test_reselection_keeps_the_best_of_the_top_k_on_fresh_episodes() -> None:
    """``reselect_top``: the K best-screened networks are re-evaluated; the best re-evaluated one wins."""
    cfg = dqn.default_config("cartpole", **{**TINY, "steps": 600, "eval_every": 100, "reselect_top": 3,
                                            "reselect_episodes": 2})
    res = dqn.train(cfg, seed=3)
    sel = res.meta["selection"]
    cands = sel["reselect"]["candidates"]
    screened = sorted(sel["history"], key=lambda h: (-h["mean"], -h["step"]))[:3]
    assert [c["step"] for c in cands] == [h["step"] for h in screened]  # the top 3 of the screening, best first
    best = max(cands, key=lambda c: (c["mean"], c["step"]))
    assert res.meta["selected_step"] == best["step"] == sel["best"]["step"]
    # The weights returned are that network's: their greedy return on the re-selection episodes matches.
    q = dqn.StaleQ(res.state_dict, res.meta)
    again = dqn.greedy_returns("cartpole", q, 2, dqn.episode_seed(3, dqn.RESELECT_STREAM))
    assert again.mean() == pytest.approx(best["mean"])
    with pytest.raises(dqn.ParamError, match="reselect_top"):
        dqn.default_config("cartpole", reselect_top=-1)


def test_sidecar_records_the_run(saved: Path) -> None:
    meta = json.loads(checkpoint_paths(saved)[1].read_text())
    assert meta["env"] == "cartpole" and meta["kind"] == "dqn" and meta["gamma"] == GAMMA
    assert meta["layers"] == [4, 64, 64, 2] and meta["encoding"] == "cartpole-state4"
    assert meta["steps"] == TINY["steps"] and meta["seed"] == 3 and meta["train_wall_s"] > 0
    assert meta["params"] == default_params("cartpole").to_dict()
    assert meta["torch_version"] == torch.__version__ and meta["sha256"] == sha256_of(saved)


def test_round_trip_numpy_matches_torch(saved: Path, tiny_cartpole: dqn.TrainResult) -> None:
    sd, meta = load_checkpoint(saved, env="cartpole")
    q = dqn.StaleQ.load("cartpole", saved)
    net = dqn.mlp(meta["layers"])
    net.load_state_dict(sd)
    rng = np.random.default_rng(0)
    states = [CartPoleState(*rng.uniform(-1, 1, 4)) for _ in range(50)]
    with torch.no_grad():
        ref = net(torch.tensor(np.array(states), dtype=torch.float32)).numpy()
        ref64 = net.double()(torch.tensor(np.array(states), dtype=torch.float64)).numpy()
    got = np.array([q(s) for s in states])
    assert got.shape == (50, 2)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got, ref64, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q.values(np.array(states)), got, rtol=0, atol=1e-12)
    for a, b in zip(sd.values(), tiny_cartpole.state_dict.values(), strict=True):
        assert torch.equal(a, b)


def test_tabular_lookup_matches_torch(tmp_path: Path) -> None:
    cfg = dqn.default_config("cliffwalking", steps=150, learning_starts=50, eval_every=150)
    res = dqn.train(cfg, seed=1)
    pt, _ = save_checkpoint(tmp_path / "cliff", res.state_dict, res.meta)
    q = dqn.StaleQ.load("cliffwalking", pt)
    net = dqn.mlp(res.meta["layers"])
    net.load_state_dict(res.state_dict)
    with torch.no_grad():
        ref = net(torch.eye(48)).numpy()
    got = np.array([q(TabularState(c, 7)) for c in range(48)])
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(dqn.encode("cliffwalking", TabularState(5, 3)), np.eye(48)[5])


def test_load_uses_weights_only(saved: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen = []
    real = torch.load

    def spy(*args, **kwargs):
        seen.append(kwargs.get("weights_only"))
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    load_checkpoint(saved, env="cartpole")
    assert seen == [True]


CALLS: list[str] = []


def _record(msg: str) -> str:
    CALLS.append(msg)
    return msg


class _Payload:
    """Unpickling this would call ``_record``: what ``weights_only=True`` must refuse to do."""

    def __reduce__(self):
        return (_record, ("unpickled code ran",))


def _rewrite(pt: Path, obj) -> None:
    """Replace the .pt with ``obj`` and update the sidecar's SHA-256 (so only torch.load can object)."""
    torch.save(obj, pt)
    side = checkpoint_paths(pt)[1]
    meta = json.loads(side.read_text())
    meta["sha256"] = sha256_of(pt)
    side.write_text(json.dumps(meta))


def test_pickled_object_is_refused(saved: Path) -> None:
    sd = torch.load(saved, weights_only=True)
    _rewrite(saved, {**sd, "0.weight": _Payload()})
    with pytest.raises(CheckpointError, match=r"weights_only") as e:
        load_checkpoint(saved, env="cartpole")
    assert saved.name in str(e.value)
    assert CALLS == []


def test_non_tensor_entries_are_refused(saved: Path) -> None:
    _rewrite(saved, {"0.weight": [1.0, 2.0], "0.bias": 3})
    with pytest.raises(CheckpointError, match="not a tensor") as e:
        load_checkpoint(saved, env="cartpole")
    assert saved.name in str(e.value)


def test_missing_checkpoint(tmp_path: Path, saved: Path) -> None:
    with pytest.raises(CheckpointError, match="not found") as e:
        load_checkpoint(tmp_path / "nothing_here.pt", env="cartpole")
    assert "nothing_here.pt" in str(e.value)
    checkpoint_paths(saved)[1].unlink()
    with pytest.raises(CheckpointError, match="sidecar file not found") as e:
        load_checkpoint(saved)
    assert "cp.json" in str(e.value)


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_corrupt_weights(saved: Path, damage: str) -> None:
    data = saved.read_bytes()
    saved.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"\x00garbage" * 64)
    with pytest.raises(CheckpointError, match="SHA-256") as e:
        load_checkpoint(saved, env="cartpole")
    assert saved.name in str(e.value)
    # With a matching digest the damage reaches torch.load, which must also fail cleanly.
    side = checkpoint_paths(saved)[1]
    meta = json.loads(side.read_text())
    meta["sha256"] = sha256_of(saved)
    side.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="cannot be loaded") as e:
        load_checkpoint(saved, env="cartpole")
    assert saved.name in str(e.value)


def test_corrupt_sidecar(saved: Path) -> None:
    side = checkpoint_paths(saved)[1]
    side.write_text('{"env": "cartpole", ')
    with pytest.raises(CheckpointError, match="not valid JSON") as e:
        load_checkpoint(saved, env="cartpole")
    assert side.name in str(e.value)


def test_wrong_environment(saved: Path) -> None:
    with pytest.raises(CheckpointError, match="trained on env 'cartpole', but 'lunarlander'") as e:
        dqn.StaleQ.load("lunarlander", saved)
    assert "cp.json" in str(e.value)


def test_shapes_must_match_sidecar(saved: Path) -> None:
    side = checkpoint_paths(saved)[1]
    meta = json.loads(side.read_text())
    meta["layers"] = [4, 32, 2]
    side.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="tensors, but layers") as e:
        load_checkpoint(saved, env="cartpole")
    assert saved.name in str(e.value)
    meta["layers"] = [4, 64, 32, 2]
    side.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"layer 1 .* need \(32, 64\)"):
        load_checkpoint(saved, env="cartpole")


def test_cli_train(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from agent.experiments.train import add_train_parser, run_train

    ap = argparse.ArgumentParser()
    add_train_parser(ap.add_subparsers(dest="cmd"))
    out = tmp_path / "lake"
    args = ap.parse_args(
        [
            "train",
            "dqn",
            "--env",
            "frozenlake",
            "--steps",
            "300",
            "--seed",
            "2",
            "--out",
            str(out),
            "--eval-episodes",
            "2",
            "--no-progress",
        ]
    )
    assert run_train(args) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["env"] == "frozenlake" and res["steps"] == 300 and res["seed"] == 2
    assert res["eval"]["episodes"] == 2 and set(res["eval"]) >= {"mean", "stderr"}
    assert Path(res["paths"]["weights"]) == out.with_suffix(".pt") and out.with_suffix(".json").is_file()
    bad = ap.parse_args(["train", "dqn", "--env", "frozenlake", "--steps", "0", "--out", str(out), "--no-progress"])
    assert run_train(bad) == 2


def test_lunarlander_encoding_is_the_observation() -> None:
    from agent.envs import make_world

    world = make_world("lunarlander")
    obs = world.reset(5)
    for a in (0, 2, 1, 3, 2):
        np.testing.assert_array_equal(dqn.encode("lunarlander", world.model_state()), obs)
        obs, *_ = world.step(a)


SHIPPED_TARGETS = {"cartpole": 2500.0, "frozenlake": 1.0, "cliffwalking": 0.88, "lunarlander": 200.0}


@pytest.mark.parametrize("env", list(SHIPPED_TARGETS))
def test_shipped_checkpoint(env: str) -> None:
    path = default_checkpoint(env)
    if not path.exists():
        pytest.skip(f"no shipped checkpoint {path.name}")
    q = dqn.StaleQ.load(env)
    meta = q.meta
    assert meta["env"] == env and meta["gamma"] == GAMMA and meta["eval"]["episodes"] >= 30
    assert meta["eval"]["mean"] >= SHIPPED_TARGETS[env] - 1e-9
    assert path.stat().st_size < 200_000
    if env == "cartpole":  # one full greedy episode in the world (2500 steps, ~0.2 s)
        assert dqn.greedy_returns(env, q, 1, seed=123).tolist() == [2500.0]
    elif env != "lunarlander":
        assert dqn.greedy_returns(env, q, 1, seed=0)[0] == pytest.approx(SHIPPED_TARGETS[env])
