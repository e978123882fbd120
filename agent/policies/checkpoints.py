"""Checkpoints of the stale networks: ``<name>.pt`` (a ``state_dict``), its ``<name>.npz`` export and a
``<name>.json`` sidecar.

The ``.pt`` file holds only tensors, written with ``torch.save`` and read with
``torch.load(path, weights_only=True)``, so loading a checkpoint never runs pickled code. The ``.npz`` holds
the same arrays in the same order, for inference without torch (:func:`load_weights`, read with
``numpy.load(allow_pickle=False)``; the stale Q is numpy and numba code, so where nothing trains — Python
3.13 without a CPU torch build, the competition's image — torch is not needed). The sidecar
says what the weights are: environment and parameters trained on, discount, layer sizes, observation
encoding, training steps, seed, wall time, final evaluation, torch version and the SHA-256 of the
``.pt`` and ``.npz`` files. Anything wrong — a missing file, garbage or truncated bytes, a sidecar for another
environment, tensors whose shapes do not match the sidecar — raises :class:`CheckpointError` naming
the file and the problem.

The shipped checkpoints are package data, ``agent/checkpoints/`` (declared in ``pyproject.toml``, so
both the ``.pt`` and the ``.json`` files are in the wheel), found through :mod:`importlib.resources`
wherever the package is installed: the repository with an editable install, ``site-packages`` after
``pip install .`` (as in the Docker image).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import math
import os
import tempfile
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.errors import CheckpointError

if TYPE_CHECKING:
    import torch

#: Version of the sidecar layout; bumped when fields change meaning.
FORMAT_VERSION = 1


def _shipped_dir() -> Path:
    """``agent/checkpoints`` as a real directory: the package's own folder when the package is on disk (an
    editable or a wheel install), else (a zip import) a copy extracted for the life of the process."""
    res = resources.files("agent") / "checkpoints"
    if isinstance(res, Path):
        return res.resolve()
    tmp = tempfile.TemporaryDirectory(prefix="pamcts-checkpoints-")
    atexit.register(tmp.cleanup)
    for item in res.iterdir():
        if item.is_file():
            (Path(tmp.name) / item.name).write_bytes(item.read_bytes())
    return Path(tmp.name)


#: The shipped checkpoints: the package data folder ``agent/checkpoints``.
CHECKPOINT_DIR = _shipped_dir()

#: Fields every sidecar must have (more may be present).
REQUIRED_FIELDS = ("format_version", "kind", "env", "params", "gamma", "layers", "encoding", "sha256")


def default_checkpoint(env: str, kind: str = "dqn") -> Path:
    """The shipped checkpoint of ``env``: ``agent/checkpoints/<kind>_<env>.pt`` (sidecar: ``.json``)."""
    return CHECKPOINT_DIR / f"{kind}_{env}.pt"


def checkpoint_paths(path: Path | str) -> tuple[Path, Path]:
    """``(weights .pt, sidecar .json)`` of ``path``, given as ``name``, ``name.pt``, ``name.npz`` or ``name.json``."""
    p = Path(path)
    if p.suffix in (".pt", ".json", ".npz"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".pt"), p.with_name(p.name + ".json")


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def _json_safe(value: Any) -> Any:
    """Plain JSON values (tuples to lists, numpy scalars to Python numbers, non-finite floats to None)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if hasattr(value, "tolist") and getattr(value, "ndim", 0) > 0:  # numpy arrays
        return _json_safe(value.tolist())
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def save_checkpoint(path: Path | str, state_dict: dict[str, torch.Tensor], meta: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``state_dict`` to ``<path>.pt`` and its ``.npz`` export, and ``meta`` (plus both SHA-256s and
    ``format_version``) to ``<path>.json``.

    ``meta`` must give at least ``kind``, ``env``, ``params``, ``gamma``, ``layers`` and ``encoding``; the
    tensors are checked against ``layers`` before anything is written. Every file is written to a
    temporary name first and then renamed, so a crash never leaves a half-written checkpoint.
    """
    import torch

    pt, side = checkpoint_paths(path)
    sd = {k: v.detach().cpu().clone().contiguous() for k, v in state_dict.items()}
    meta = {**_json_safe(meta), "format_version": FORMAT_VERSION, "torch_version": torch.__version__}
    missing = [f for f in REQUIRED_FIELDS if f not in meta and f != "sha256"]
    if missing:
        raise CheckpointError(side, f"sidecar lacks {', '.join(missing)}")
    check_shapes(pt, sd, meta["layers"])
    pt.parent.mkdir(parents=True, exist_ok=True)
    tmp_pt, tmp_side = pt.with_name(pt.name + ".tmp"), side.with_name(side.name + ".tmp")
    torch.save(sd, tmp_pt)
    meta["sha256"] = sha256_of(tmp_pt)
    npz, tmp_npz = _write_npz(pt, sd)
    meta["npz_sha256"] = sha256_of(tmp_npz)
    tmp_side.write_text(json.dumps(meta, indent=2, allow_nan=False) + "\n")
    os.replace(tmp_pt, pt)
    os.replace(tmp_npz, npz)
    os.replace(tmp_side, side)
    return pt, side


def _write_npz(pt: Path, state_dict: dict[str, Any]) -> tuple[Path, Path]:
    """The arrays of ``state_dict``, in order, to a temporary file beside ``<name>.npz``: ``(npz, temporary)``."""
    npz = pt.with_suffix(".npz")
    tmp = npz.with_name(npz.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{k: v.numpy() for k, v in state_dict.items()})
    return npz, tmp


def export_npz(path: Path | str) -> Path:
    """Add the ``.npz`` export to a checkpoint written without one (its sidecar gains ``npz_sha256``); needs torch."""
    pt, side = checkpoint_paths(path)
    sd, meta = load_checkpoint(pt)
    npz, tmp_npz = _write_npz(pt, sd)
    meta["npz_sha256"] = sha256_of(tmp_npz)
    tmp_side = side.with_name(side.name + ".tmp")
    tmp_side.write_text(json.dumps(meta, indent=2, allow_nan=False) + "\n")
    os.replace(tmp_npz, npz)
    os.replace(tmp_side, side)
    return npz


def read_sidecar(path: Path | str) -> dict[str, Any]:
    """The sidecar of checkpoint ``path``, checked for the required fields."""
    _, side = checkpoint_paths(path)
    if not side.is_file():
        raise CheckpointError(side, "sidecar file not found")
    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(side, f"sidecar is not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(side, f"sidecar must be a JSON object, got {type(meta).__name__}")
    missing = [f for f in REQUIRED_FIELDS if f not in meta]
    if missing:
        raise CheckpointError(side, f"sidecar lacks {', '.join(missing)}")
    if meta["format_version"] != FORMAT_VERSION:
        raise CheckpointError(side, f"format_version {meta['format_version']!r}, this code reads {FORMAT_VERSION}")
    layers = meta["layers"]
    if not (isinstance(layers, list) and len(layers) >= 2 and all(isinstance(n, int) and n > 0 for n in layers)):
        raise CheckpointError(side, f"layers must be a list of >= 2 positive ints, got {layers!r}")
    return meta


def check_shapes(path: Path | str, state_dict: Any, layers: list[int]) -> None:
    """``state_dict`` is an MLP of ``layers``: (weight, bias) pairs in order, finite floating tensors (or arrays)."""
    if not isinstance(state_dict, dict) or not state_dict:
        raise CheckpointError(path, f"expected a non-empty state_dict, got {type(state_dict).__name__}")
    for k, v in state_dict.items():
        _check_values(path, k, v)
    tensors = list(state_dict.items())
    n_lin = len(layers) - 1
    if len(tensors) != 2 * n_lin:
        raise CheckpointError(path, f"{len(tensors)} tensors, but layers {layers} need {2 * n_lin} (weight, bias)")
    for i in range(n_lin):
        (kw, w), (kb, b) = tensors[2 * i], tensors[2 * i + 1]
        want_w, want_b = (layers[i + 1], layers[i]), (layers[i + 1],)
        if tuple(w.shape) != want_w or tuple(b.shape) != want_b:
            raise CheckpointError(
                path,
                f"layer {i} ({kw}, {kb}) has shapes {tuple(w.shape)}, {tuple(b.shape)}; "
                f"the sidecar's layers {layers} need {want_w}, {want_b}",
            )


def _check_values(path: Path | str, key: str, value: Any) -> None:
    """``value`` is a finite floating torch tensor or numpy array."""
    if isinstance(value, np.ndarray):
        if not np.issubdtype(value.dtype, np.floating):
            raise CheckpointError(path, f"tensor {key!r} has dtype {value.dtype}, expected floating point")
        finite = bool(np.isfinite(value).all())
    elif type(value).__module__.startswith("torch") and hasattr(value, "is_floating_point"):
        import torch

        if not value.is_floating_point():
            raise CheckpointError(path, f"tensor {key!r} has dtype {value.dtype}, expected floating point")
        finite = bool(torch.isfinite(value).all())
    else:
        raise CheckpointError(path, f"entry {key!r} is a {type(value).__name__}, not a tensor")
    if not finite:
        raise CheckpointError(path, f"tensor {key!r} holds non-finite values")


def _checked_sidecar(path: Path | str, env: str | None, kind: str | None) -> tuple[Path, Path, dict[str, Any]]:
    """``(pt, sidecar path, sidecar)`` of an existing checkpoint whose sidecar matches ``env`` and ``kind``."""
    pt, side = checkpoint_paths(path)
    if not pt.is_file():
        raise CheckpointError(pt, "weights file not found" + (f" (no shipped checkpoint for {env!r}?)" if env else ""))
    meta = read_sidecar(pt)
    if env is not None and meta["env"] != env:
        raise CheckpointError(side, f"trained on env {meta['env']!r}, but {env!r} was requested")
    if kind is not None and meta["kind"] != kind:
        raise CheckpointError(side, f"is a {meta['kind']!r} checkpoint, but {kind!r} was requested")
    return pt, side, meta


def _check_digest(path: Path, want: Any) -> None:
    digest = sha256_of(path)
    if digest != want:
        raise CheckpointError(
            path,
            f"SHA-256 {digest[:12]}… does not match the sidecar's {str(want)[:12]}… "
            "(truncated, corrupted or replaced file)",
        )


def load_checkpoint(
    path: Path | str, env: str | None = None, kind: str | None = None
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """``(state_dict, sidecar)`` of checkpoint ``path``; ``env`` / ``kind``, if given, must match the sidecar.

    Raises :class:`CheckpointError` for a missing or unreadable file, a ``.pt`` whose bytes differ from
    the sidecar's SHA-256 (truncated, corrupted or replaced), anything ``torch.load(weights_only=True)``
    refuses (such as pickled objects other than tensors and containers), a sidecar for another
    environment or kind, and tensors whose shapes do not match the sidecar's ``layers``.
    """
    pt, _, meta = _checked_sidecar(path, env, kind)
    _check_digest(pt, meta["sha256"])
    try:
        import torch
    except ImportError:
        raise CheckpointError(pt, "reading a .pt needs torch, which is not installed (pip install 'pamcts[train]')") \
            from None
    try:
        sd = torch.load(pt, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types (UnpicklingError, RuntimeError, EOFError, ...)
        raise CheckpointError(
            pt,
            f"cannot be loaded with torch.load(weights_only=True): {type(e).__name__}: "
            f"{str(e).splitlines()[0] if str(e) else ''}",
        ) from None
    check_shapes(pt, sd, meta["layers"])
    return sd, meta


def load_weights(
    path: Path | str, env: str | None = None, kind: str | None = None
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, sidecar)`` of checkpoint ``path`` for inference, the weights as numpy arrays in order: from its
    ``.npz`` export where the sidecar records one (no torch needed), else from the ``.pt`` through torch.

    The same checks as :func:`load_checkpoint`, with ``numpy.load(allow_pickle=False)`` on the ``.npz``.
    """
    pt, _, meta = _checked_sidecar(path, env, kind)
    npz = pt.with_suffix(".npz")
    if "npz_sha256" not in meta or not npz.is_file():
        sd, meta = load_checkpoint(pt, env, kind)
        return {k: v.detach().cpu().numpy() for k, v in sd.items()}, meta
    _check_digest(npz, meta["npz_sha256"])
    try:
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as e:  # noqa: BLE001 - numpy raises many types (ValueError, BadZipFile, EOFError, ...)
        raise CheckpointError(npz, f"cannot be loaded by numpy.load(allow_pickle=False): {type(e).__name__}") from None
    check_shapes(npz, arrays, meta["layers"])
    return arrays, meta


__all__ = [
    "CHECKPOINT_DIR",
    "CheckpointError",
    "check_shapes",
    "checkpoint_paths",
    "default_checkpoint",
    "export_npz",
    "load_checkpoint",
    "load_weights",
    "read_sidecar",
    "save_checkpoint",
]
