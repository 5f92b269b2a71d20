"""Checkpoint folders: ``config.json`` (with ``type`` and ``format_version``) + safetensors weights.

Shared by every model the package ships. Nothing is ever unpickled: weights are read with safetensors only,
and every mismatch is a :class:`~impedance_diffusion.errors.CheckpointError` naming the file. Every file is
written atomically through :mod:`impedance_diffusion.atomic_io`, so it gets the user's umask (0644 under 022).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from safetensors.torch import save as safetensors_bytes

from impedance_diffusion.atomic_io import write_bytes_atomic, write_text_atomic
from impedance_diffusion.errors import CheckpointError, ConfigError, short_repr
from impedance_diffusion.input_files import read_bytes_bounded

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
MAX_CONFIG_BYTES = 1 << 20
"""Largest checkpoint ``config.json`` read (1 MiB)."""
#: What each checkpoint ``kind`` (a key of ``config.json``) is: the model it holds and who loads it.
CHECKPOINT_KINDS = {
    "topview": "a top-view planner checkpoint",
    "fpv": "an FPV planner checkpoint",
    "detector": "an obstacle detector checkpoint",
}


def read_json_file(
    path: str | os.PathLike, what: str = "JSON file", max_bytes: int = MAX_CONFIG_BYTES
) -> Any:
    """Parse a small JSON file, reading at most ``max_bytes + 1`` bytes.

    Raises:
        CheckpointError: unreadable, not a regular file, larger than ``max_bytes``, not UTF-8, not JSON or
            nested too deep (one line naming the file, never quoting it).
    """
    data = read_bytes_bounded(path, max_bytes, what, error=CheckpointError)  # a regular file only
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CheckpointError(
            f"{path}: {what} is not UTF-8 text (invalid byte at offset {exc.start})"
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise CheckpointError(
            f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    except RecursionError:
        raise CheckpointError(f"{path}: not valid JSON (nested too deep)") from None


def check_kind(
    meta: dict[str, Any],
    cfg: Path,
    kinds: Collection[str],
    undeclared: Mapping[int, str] | None = None,
) -> str:
    """The ``kind`` a checkpoint config declares, refused unless it is one of ``kinds``.

    Args:
        meta: the parsed ``config.json``.
        cfg: its path, for the message.
        kinds: the kinds the caller loads (keys of :data:`CHECKPOINT_KINDS`).
        undeclared: per format version written before kinds were declared, the kind its folders hold.

    Raises:
        CheckpointError: (one line) no kind declared, or another kind than ``kinds``.
    """
    expected = " or ".join(repr(k) for k in kinds)
    kind = meta.get("kind")
    if kind is None and undeclared is not None:
        version = meta.get("format_version")
        kind = undeclared.get(version) if isinstance(version, int) and not isinstance(version, bool) else None
    if kind is None:
        raise CheckpointError(f"{cfg}: declares no 'kind' (expected {expected})")
    if kind not in kinds:
        what = CHECKPOINT_KINDS.get(kind) if isinstance(kind, str) else None
        raise CheckpointError(
            f"{cfg}: kind is {short_repr(kind)}{f' ({what})' if what else ''}, expected {expected}"
        )
    return kind


def read_typed_config(
    path: str | os.PathLike,
    checkpoint_type: str,
    format_version: int | Collection[int],
    kinds: Collection[str] | None = None,
    undeclared_kinds: Mapping[int, str] | None = None,
) -> dict[str, Any]:
    """Read ``path/config.json`` and check its ``kind``, ``type`` and ``format_version``.

    Args:
        path: checkpoint folder.
        checkpoint_type: the expected ``type``.
        format_version: the supported version, or a collection of supported versions.
        kinds: the accepted ``kind`` values (checked first, so a checkpoint of another model says which kind
            it is); None: not checked.
        undeclared_kinds: see :func:`check_kind`.

    Raises:
        CheckpointError: missing folder / file, invalid JSON, wrong kind or type, unsupported version.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise CheckpointError(f"{folder}: checkpoint folder does not exist")
    cfg = folder / CONFIG_NAME
    if not cfg.is_file():
        raise CheckpointError(f"{folder}: missing {CONFIG_NAME}")
    meta = read_json_file(cfg, "checkpoint config")
    if kinds is not None and isinstance(meta, dict):
        check_kind(meta, cfg, kinds, undeclared_kinds)
    if not isinstance(meta, dict) or meta.get("type") != checkpoint_type:
        found = meta.get("type") if isinstance(meta, dict) else type(meta).__name__
        raise CheckpointError(f"{cfg}: type is {short_repr(found)}, expected {short_repr(checkpoint_type)}")
    supported = (format_version,) if isinstance(format_version, int) else tuple(format_version)
    version = meta.get("format_version")
    if isinstance(version, bool) or version not in supported:
        expected = supported[0] if len(supported) == 1 else f"one of {sorted(supported)}"
        raise CheckpointError(
            f"{cfg}: format_version {short_repr(version)} is not supported (expected {expected})"
        )
    return meta


def load_matching_state(
    folder: str | os.PathLike, model: torch.nn.Module, weights_name: str = WEIGHTS_NAME
) -> None:
    """Load ``folder/weights_name`` into ``model``: same keys, same shapes, finite values, or an error.

    Args:
        folder: checkpoint folder.
        model: the module whose ``state_dict`` the file must match exactly.
        weights_name: ``/``-separated path of the safetensors file inside ``folder``.
    """
    weights = Path(folder) / weights_name
    if not weights.is_file():
        raise CheckpointError(f"{folder}: missing {weights_name}")
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{weights}: cannot read weights ({exc})") from exc
    expected = model.state_dict()
    missing, unexpected = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(
            f"{weights}: weights do not match the configuration "
            f"(missing {missing[:3]}{'...' if len(missing) > 3 else ''}, "
            f"unexpected {unexpected[:3]}{'...' if len(unexpected) > 3 else ''})"
        )
    for key, tensor in state.items():
        if tensor.shape != expected[key].shape:
            raise CheckpointError(
                f"{weights}: tensor '{key}' has shape {tuple(tensor.shape)}, "
                f"the configuration expects {tuple(expected[key].shape)}"
            )
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise CheckpointError(f"{weights}: tensor '{key}' holds non-finite values")
    model.load_state_dict(state)


def load_configured_model(
    folder: str | os.PathLike,
    meta: Mapping[str, Any],
    config_cls: Any,
    build: Callable[[Any], torch.nn.Module],
) -> Any:
    """The model a checkpoint folder holds, in eval mode: ``meta["model"]`` (its parsed ``config.json``) read by
    ``config_cls.from_dict``, the network ``build(config)``, its weights loaded by :func:`load_matching_state`.

    Raises:
        CheckpointError: (one line naming ``config.json``) an invalid model configuration, or weights that do
            not match it.
    """
    cfg = Path(folder) / CONFIG_NAME
    try:
        config = config_cls.from_dict(meta.get("model", {}), source=str(cfg))
    except (ConfigError, TypeError) as exc:
        reason = str(exc).removeprefix(f"{cfg}: ")
        raise CheckpointError(f"{cfg}: invalid model configuration ({reason})") from exc
    model = build(config)
    load_matching_state(folder, model)
    return model.eval()


def copy_matching_tensors(model: torch.nn.Module, source: dict[str, torch.Tensor]) -> list[str]:
    """Copy into ``model`` every tensor of ``source`` whose name and shape match one of its own (a warm start
    from a checkpoint of another configuration); returns the names copied."""
    state = model.state_dict()
    copied = [k for k, v in source.items() if k in state and state[k].shape == v.shape]
    model.load_state_dict({**state, **{k: source[k] for k in copied}})
    return copied


def write_safetensors(
    path: str | os.PathLike, tensors: dict[str, torch.Tensor], metadata: dict[str, str] | None = None
) -> Path:
    """Write ``tensors`` (moved to CPU, made contiguous) as a safetensors file, atomically.

    Returns:
        The file path.
    """
    path = Path(path)
    cpu = {k: v.detach().to("cpu").contiguous() for k, v in tensors.items()}
    write_bytes_atomic(path, safetensors_bytes(cpu, metadata=metadata))
    return path


def write_typed_config(
    path: str | os.PathLike, checkpoint_type: str, format_version: int, meta: dict[str, Any]
) -> Path:
    """Write ``path/config.json``: ``type``, ``format_version`` and then ``meta`` (with its ``kind``), atomically.

    Returns:
        The file path.
    """
    config = {"type": checkpoint_type, "format_version": format_version, **meta}
    target = Path(path) / CONFIG_NAME
    write_text_atomic(target, json.dumps(config, indent=2) + "\n")
    return target


def write_checkpoint(
    path: str | os.PathLike,
    model: torch.nn.Module,
    checkpoint_type: str,
    format_version: int,
    meta: dict[str, Any],
) -> Path:
    """Write ``model.safetensors`` and ``config.json`` (``type``, ``format_version`` and ``meta``) into ``path``."""
    folder = Path(path)
    write_safetensors(folder / WEIGHTS_NAME, model.state_dict(), metadata={"type": checkpoint_type})
    write_typed_config(folder, checkpoint_type, format_version, meta)
    return folder
