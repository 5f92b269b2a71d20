"""How the diffusion planner's network runs: thread count and inference backend.

Two backends evaluate the same denoiser:

- ``"torch"``: the ``TopViewDiffusionModel`` itself (channels-last memory layout).
- ``"onnx"``: ONNX Runtime on an export of the same network (the optional ``[onnx]`` extra: ``onnxruntime``,
  plus ``onnx`` to export). The export is written once per set of weights into a cache folder
  (``$IMPDIFF_CACHE_DIR/onnx``, default ``~/.cache/impdiff/onnx``), checked against the torch network on a
  random batch before it is kept, and loaded from there afterwards. Outputs agree with torch to about 1e-6.
- ``"auto"``: ONNX Runtime where it is installed and the export works, else torch.

Both backends look the same to the sampler: :func:`make_denoiser` returns a ``torch.nn.Module`` with the
model's ``config`` and ``forward(noisy_mask, image, timesteps, endpoints)``, so the denoising loop
(:func:`~impedance_diffusion.planning.diffusion.sampler.sample_masks`) is the same code for both.

Threads: :func:`default_threads` uses at most 2 and never more than the cores left free by the current load
(a 2-core machine running another busy process gets 1), since an oversubscribed CPU slows a small network
down by an order of magnitude.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import torch

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.validation import check_choice, check_int, check_optional

logger = logging.getLogger(__name__)

BACKENDS = ("torch", "onnx", "auto")
MAX_THREADS = 256
DEFAULT_MAX_THREADS = 2
#: Largest difference between the ONNX Runtime and torch outputs accepted when an export is checked.
EXPORT_TOLERANCE = 1e-3
ONNX_OPSET = 17


@dataclass(frozen=True)
class RuntimeConfig:
    """How the network runs.

    Attributes:
        threads: intra-op CPU threads; None: :func:`default_threads`.
        backend: ``"torch"``, ``"onnx"`` (ONNX Runtime; fails when it is not installed) or ``"auto"``
            (ONNX Runtime when installed, else torch).
        channels_last: torch backend: keep the network's weights in channels-last memory layout.
    """

    threads: int | None = None
    backend: str = "torch"
    channels_last: bool = False

    def __post_init__(self) -> None:
        src = "RuntimeConfig"
        check_optional(check_int, src, "threads", self.threads, 1, MAX_THREADS)
        check_choice(src, "backend", self.backend, BACKENDS)


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_threads(max_threads: int = DEFAULT_MAX_THREADS) -> int:
    """Threads for one planner process: ``OMP_NUM_THREADS`` when set, else the cores left free by the load.

    ``min(max_threads, cores - floor(1-minute load average))``, at least 1.
    """
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return min(int(env), MAX_THREADS)
    cores = usable_cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    free = cores - math.floor(load) if math.isfinite(load) else cores
    return max(1, min(max_threads, cores, free))


def apply_threads(threads: int) -> None:
    """Set torch's intra-op threads (and one inter-op thread, where torch still allows it)."""
    torch.set_num_threads(threads)
    with contextlib.suppress(RuntimeError):  # allowed only before the first parallel work
        torch.set_num_interop_threads(1)


def onnx_runtime_available() -> bool:
    """Whether ``onnxruntime`` can be imported."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def cache_dir() -> Path:
    """Folder of the ONNX exports (``$IMPDIFF_CACHE_DIR/onnx``, default ``~/.cache/impdiff/onnx``)."""
    root = os.environ.get("IMPDIFF_CACHE_DIR")
    return Path(root) / "onnx" if root else Path.home() / ".cache" / "impdiff" / "onnx"


def weights_digest(model: torch.nn.Module) -> str:
    """SHA-256 (hex, 16 digits) of the model's configuration and weights: the key of its ONNX export."""
    digest = hashlib.sha256(repr(getattr(model, "config", None)).encode())
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    digest.update(f"opset{ONNX_OPSET}".encode())
    return digest.hexdigest()[:16]


class _Wrapped(torch.nn.Module):
    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, x, image, timesteps, endpoints):  # noqa: D102
        return self.model(x, image, timesteps, endpoints)


def _example_inputs(model: torch.nn.Module, batch: int = 2) -> tuple[torch.Tensor, ...]:
    cfg = model.config
    s = cfg.sample_size
    gen = torch.Generator().manual_seed(0)
    return (
        torch.randn(batch, 3, s, s, generator=gen),
        torch.rand(batch, 3, s, s, generator=gen) * 2 - 1,
        torch.full((batch,), cfg.num_train_timesteps // 2, dtype=torch.long),
        torch.rand(batch, 2, s, s, generator=gen) * 2 - 1,
    )


def export_onnx(model: torch.nn.Module, path: Path) -> Path:
    """Export ``model`` (with endpoint conditioning) to ONNX at ``path`` (atomically), batch size dynamic.

    Raises:
        ImportError: the ``onnx`` package (which torch's exporter needs) is not installed.
    """
    import io
    import warnings

    from impedance_diffusion.atomic_io import write_bytes_atomic

    if not model.config.endpoint_condition:
        raise ConfigError("the ONNX backend needs a model with endpoint_condition=True")
    buffer = io.BytesIO()
    names = ("noisy_mask", "image", "timesteps", "endpoints")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            _Wrapped(model.eval()),
            _example_inputs(model),
            buffer,
            dynamo=False,
            input_names=list(names),
            output_names=["x0"],
            dynamic_axes={name: {0: "batch"} for name in (*names, "x0")},
            opset_version=ONNX_OPSET,
        )
    write_bytes_atomic(path, buffer.getvalue())
    return path


class OnnxDenoiser(torch.nn.Module):
    """The denoiser evaluated by ONNX Runtime, with the torch model's interface.

    Args:
        config: the model's ``DiffusionModelConfig``.
        onnx_path: the exported network.
        threads: intra-op threads of the session (spinning off, so idle threads leave the cores to others).
    """

    def __init__(self, config, onnx_path: Path, threads: int) -> None:
        import onnxruntime as ort

        super().__init__()
        self.config = config
        # the sampler reads the device from the first parameter
        self._device_anchor = torch.nn.Parameter(torch.zeros(0), requires_grad=False)
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        options.log_severity_level = 3
        self.session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])

    def forward(
        self,
        noisy_mask: torch.Tensor,
        image: torch.Tensor,
        timesteps: torch.Tensor,
        endpoints: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predict x0 (see ``TopViewDiffusionModel.forward``); (B, 3, S, S) float32 on the CPU."""
        if endpoints is None:
            raise ValueError("this model is conditioned on the endpoints: pass endpoints (B, 2, S, S)")
        feeds = {
            "noisy_mask": noisy_mask.detach().float().contiguous().numpy(),
            "image": image.detach().float().contiguous().numpy(),
            "timesteps": timesteps.detach().long().contiguous().numpy(),
            "endpoints": endpoints.detach().float().contiguous().numpy(),
        }
        return torch.from_numpy(self.session.run(None, feeds)[0])


def checkpoint_key(folder: str | os.PathLike) -> str | None:
    """SHA-256 (hex, 16 digits) of a checkpoint folder's model configuration and weight file, or None.

    The key of the folder's ONNX export, computed without building the network.
    """
    import json

    folder = Path(folder)
    names = ("unet/diffusion_pytorch_model.safetensors", "model.safetensors")
    weights = next((folder / name for name in names if (folder / name).is_file()), None)
    try:
        meta = json.loads((folder / "config.json").read_text(encoding="utf-8"))
        digest = hashlib.sha256(json.dumps(meta.get("model"), sort_keys=True).encode())
        if weights is None:
            return None
        with weights.open("rb") as handle:
            while chunk := handle.read(1 << 20):
                digest.update(chunk)
    except (OSError, ValueError, AttributeError):
        return None
    digest.update(f"opset{ONNX_OPSET}".encode())
    return digest.hexdigest()[:16]


def _export_path(key: str) -> Path:
    return cache_dir() / f"topview_{key}.onnx"


def cached_onnx_denoiser(folder: str | os.PathLike, runtime: RuntimeConfig) -> OnnxDenoiser | None:
    """The ONNX Runtime denoiser of a checkpoint folder from an earlier export, without building the network.

    None when ``runtime`` asks for torch, ONNX Runtime is missing or the folder has no export yet.
    """
    if runtime.backend == "torch" or not onnx_runtime_available():
        return None
    key = checkpoint_key(folder)
    if key is None or not _export_path(key).is_file():
        return None
    from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig
    from impedance_diffusion.planning.diffusion.model import read_checkpoint_config

    try:
        config = DiffusionModelConfig.from_dict(read_checkpoint_config(folder).get("model", {}))
        return OnnxDenoiser(config, _export_path(key), runtime.threads or default_threads())
    except Exception as exc:  # noqa: BLE001  (a damaged cache entry: the caller exports again)
        logger.info("cached ONNX export unusable (%s): rebuilding", exc)
        return None


def onnx_denoiser(model: torch.nn.Module, threads: int, cache_key: str | None = None) -> OnnxDenoiser:
    """ONNX Runtime denoiser of ``model``, exporting (and checking) it into :func:`cache_dir` the first time.

    Args:
        model: the torch network.
        threads: the session's intra-op threads.
        cache_key: name of the export in the cache (default :func:`weights_digest`; checkpoints loaded from
            a folder use :func:`checkpoint_key`, so that a later process finds the export without the network).

    Raises:
        ImportError: ``onnxruntime`` missing, or ``onnx`` missing when there is no cached export yet.
        RuntimeError: the export's output differs from the torch network's by more than ``EXPORT_TOLERANCE``.
    """
    import onnxruntime  # noqa: F401  (fail before any export work)

    path = _export_path(cache_key or weights_digest(model))
    fresh = not path.is_file()
    if fresh:
        logger.info("exporting the denoiser to %s (once per checkpoint)", path)
        export_onnx(model, path)
    denoiser = OnnxDenoiser(model.config, path, threads)
    if fresh:
        inputs = _example_inputs(model)
        with torch.no_grad():
            diff = float((denoiser(*inputs) - model(*inputs)).abs().max())
        if not diff <= EXPORT_TOLERANCE:
            path.unlink(missing_ok=True)
            raise RuntimeError(f"ONNX export differs from the torch network by {diff:.2e}")
    return denoiser


def make_denoiser(
    model: torch.nn.Module, runtime: RuntimeConfig, threads: int, cache_key: str | None = None
) -> torch.nn.Module:
    """The module the sampler calls: the torch model itself, or its ONNX Runtime twin.

    With ``backend="auto"`` any failure to use ONNX Runtime falls back to torch (logged at INFO).

    Raises:
        ConfigError: ``backend="onnx"`` and ONNX Runtime cannot be used (names the reason).
    """
    if isinstance(model, OnnxDenoiser):
        return model
    if runtime.backend in ("onnx", "auto"):
        try:
            return onnx_denoiser(model, threads, cache_key)
        except (ImportError, RuntimeError, OSError) as exc:
            if runtime.backend == "onnx":
                raise ConfigError(
                    f"backend 'onnx' is unavailable ({type(exc).__name__}: {exc}); install the [onnx] extra "
                    "or use backend 'torch'"
                ) from None
            logger.info("ONNX Runtime unavailable (%s): using torch", exc)
    if runtime.channels_last:
        model = model.to(memory_format=torch.channels_last)
    return model


def prepare_runtime(
    model: torch.nn.Module, runtime: RuntimeConfig, cache_key: str | None = None
) -> torch.nn.Module:
    """Apply ``runtime``'s threads (``runtime.threads`` or :func:`default_threads`) and build the denoiser."""
    threads = runtime.threads or default_threads()
    apply_threads(threads)
    return make_denoiser(model, runtime, threads, cache_key)
