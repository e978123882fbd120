"""The ``.npz`` export of a checkpoint: the stale Q's weights for inference without torch."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from agent.policies import dqn  # noqa: E402
from agent.policies.checkpoints import (  # noqa: E402
    CHECKPOINT_DIR,
    CheckpointError,
    checkpoint_paths,
    load_checkpoint,
    load_weights,
    save_checkpoint,
    sha256_of,
)

SHIPPED = sorted(CHECKPOINT_DIR.glob("dqn_*.pt"))


def _tiny(tmp_path: Path) -> Path:
    """A small CartPole MLP's checkpoint, written as training writes one."""
    net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.ReLU(), torch.nn.Linear(8, 2))
    meta = {"kind": "dqn", "env": "cartpole", "params": {}, "gamma": 0.99, "layers": [4, 8, 2], "encoding": "raw"}
    pt, _ = save_checkpoint(tmp_path / "cp", net.state_dict(), meta)
    return pt


def _same(arrays: dict, tensors: dict) -> None:
    assert list(arrays) == list(tensors)
    for k, v in tensors.items():
        np.testing.assert_array_equal(arrays[k], v.numpy())
        assert arrays[k].dtype == v.numpy().dtype


@pytest.mark.parametrize("pt", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_exports_hold_the_same_weights(pt: Path) -> None:
    meta = json.loads(checkpoint_paths(pt)[1].read_text())
    assert meta["npz_sha256"] == sha256_of(pt.with_suffix(".npz"))
    arrays, _ = load_weights(pt)
    _same(arrays, load_checkpoint(pt)[0])


def test_a_saved_checkpoint_has_its_export(tmp_path: Path) -> None:
    pt = _tiny(tmp_path)
    assert pt.with_suffix(".npz").is_file()
    _same(load_weights(pt, env="cartpole", kind="dqn")[0], load_checkpoint(pt)[0])


def test_without_the_export_the_pt_is_read(tmp_path: Path) -> None:
    pt = _tiny(tmp_path)
    pt.with_suffix(".npz").unlink()
    _same(load_weights(pt)[0], load_checkpoint(pt)[0])


def test_a_damaged_export_is_refused(tmp_path: Path) -> None:
    pt = _tiny(tmp_path)
    npz = pt.with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="SHA-256") as e:
        load_weights(pt)
    assert npz.name in str(e.value)


def test_pickled_objects_in_the_export_are_refused(tmp_path: Path) -> None:
    pt = _tiny(tmp_path)
    npz = pt.with_suffix(".npz")
    with open(npz, "wb") as f:
        np.savez(f, **{"0.weight": np.array([object()], dtype=object), "0.bias": np.zeros(8)})
    side = checkpoint_paths(pt)[1]
    meta = json.loads(side.read_text())
    meta["npz_sha256"] = sha256_of(npz)
    side.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="allow_pickle=False"):
        load_weights(pt)


def test_without_torch_the_stale_q_loads_from_the_export(monkeypatch: pytest.MonkeyPatch) -> None:
    with_torch = dqn.StaleQ.load("cartpole")
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` raises ImportError from here on
    without = dqn.StaleQ.load("cartpole")
    x = np.array([0.01, -0.2, 0.03, 0.1])
    np.testing.assert_array_equal(without.weights[0][0], with_torch.weights[0][0])
    from agent.models.cartpole import CartPoleState

    state = CartPoleState(*x)
    np.testing.assert_array_equal(without(state), with_torch(state))
    with pytest.raises(CheckpointError, match="needs torch"):
        load_checkpoint(CHECKPOINT_DIR / "dqn_cartpole.pt")
