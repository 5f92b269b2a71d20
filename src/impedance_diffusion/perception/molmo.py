"""Molmo-7B-O scene reader (the paper's VLM), run locally through ``transformers``.

Molmo's model code lives in its Hugging Face repository, so loading it executes that code: the reader
therefore needs an explicit ``trust_remote_code=True`` (also for a local folder, whose Python files are run
just the same) and, for a Hub id, a pinned ``revision`` (a commit hash). A local folder is named by an
explicit path (absolute, or starting with ``.`` or ``~``); a Hub-style id that also names a folder under the
working directory is refused as ambiguous, so a planted folder cannot stand in for the pinned Hub model.
Both checks run when the reader is built, before anything is imported or read from the model folder. Weights are
never downloaded implicitly: they are read from the local Hugging Face cache (``local_files_only=True``)
unless ``allow_download=True``. The 4-bit checkpoint needs a CUDA GPU and the ``[vlm]`` extra
(transformers, bitsandbytes, einops); all of it is imported only when the model is first used.

The reader asks Molmo twice (``mode="both"``): the paper's description prompt for the free text, and a
pointing prompt whose ``<point>`` tags give each obstacle's name and image position.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.errors import ImpedanceDiffusionError, field_error, short_repr
from impedance_diffusion.perception.base import PAPER_PROMPT, SceneDescription, check_image
from impedance_diffusion.perception.parsing import parse_molmo_points, strip_point_tags

logger = logging.getLogger(__name__)

DEFAULT_MOLMO_MODEL = "cyan2k/molmo-7B-O-bnb-4bit"
POINT_PROMPT = "Point to every obstacle on the white background of the drone arena and name each one."
_COMMIT_RE = re.compile(r"^[0-9a-f]{40}$")
_MODES = ("both", "point", "describe")

Generate = Callable[[Any, str], str]
"""A generation function: ``(PIL image, prompt) -> answer text`` (injectable for tests)."""


@dataclass(frozen=True)
class MolmoConfig:
    """Settings of the Molmo reader.

    Attributes:
        model_id: Hugging Face model id or a local model folder.
        revision: the commit hash (40 hex digits) to load; required for a Hub id, ignored for a local folder.
        trust_remote_code: must be True: Molmo's model code is executed from the model repository.
        allow_download: allow fetching missing files from the Hub (default: local cache only).
        device: ``"cuda"`` (required by the 4-bit checkpoint) or ``"cuda:N"``; ``"cpu"`` only for
            unquantised local checkpoints.
        mode: ``"both"`` (describe + point), ``"point"`` or ``"describe"``.
        describe_prompt: the description prompt (the paper's by default).
        point_prompt: the pointing prompt.
        max_new_tokens: generation budget per prompt.
        cache_dir: Hugging Face cache folder; None uses the default (``HF_HOME``).
    """

    model_id: str = DEFAULT_MOLMO_MODEL
    revision: str | None = None
    trust_remote_code: bool = False
    allow_download: bool = False
    device: str = "cuda"
    mode: str = "both"
    describe_prompt: str = PAPER_PROMPT
    point_prompt: str = POINT_PROMPT
    max_new_tokens: int = 300
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        src = "MolmoConfig"
        for name in ("model_id", "describe_prompt", "point_prompt", "device"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise field_error(src, name, value, "must be a non-empty string")
        for name in ("trust_remote_code", "allow_download"):
            if not isinstance(getattr(self, name), bool):
                raise field_error(src, name, getattr(self, name), "must be true or false")
        if self.mode not in _MODES:
            raise field_error(src, "mode", self.mode, f"must be one of {list(_MODES)}")
        if (
            isinstance(self.max_new_tokens, bool)
            or not isinstance(self.max_new_tokens, int)
            or not (1 <= self.max_new_tokens <= 4096)
        ):
            raise field_error(src, "max_new_tokens", self.max_new_tokens, "must be an integer in [1, 4096]")
        if self.revision is not None and not isinstance(self.revision, str):
            raise field_error(src, "revision", self.revision, "must be a commit hash string")

    @property
    def is_local(self) -> bool:
        """Whether ``model_id`` names an existing local folder."""
        return Path(self.model_id).expanduser().is_dir()

    @property
    def is_explicit_path(self) -> bool:
        """Whether ``model_id`` is written as a path (absolute, or starting with ``.`` or ``~``), not a Hub id."""
        return self.model_id.startswith((".", "~")) or Path(self.model_id).is_absolute()


class MolmoReader:
    """Scene reader backed by Molmo-7B-O.

    Args:
        config: reader settings; ``trust_remote_code`` must be True and a ``revision`` commit pinned.
        generate: replaces the model (``(PIL image, prompt) -> answer``); for tests and custom runtimes.
            When given, nothing is loaded and the trust/revision checks are skipped. Constructing the
            reader loads nothing either: the model is loaded on the first :meth:`read`.

    Raises:
        ConfigError: remote code not trusted, or no pinned revision for a Hub model id.
    """

    name = "molmo"

    def __init__(self, config: MolmoConfig | None = None, generate: Generate | None = None) -> None:
        self.config = config if config is not None else MolmoConfig()
        if generate is None:
            self._check_opt_in()
        self._generate = generate
        self._model: Any = None
        self._processor: Any = None

    def _check_opt_in(self) -> None:
        cfg = self.config
        if not cfg.trust_remote_code:
            where = "the local folder" if cfg.is_local else "its repository"
            raise field_error(
                "MolmoConfig",
                "trust_remote_code",
                False,
                f"loading {short_repr(cfg.model_id, 60)} runs model code from {where}; set "
                "trust_remote_code=True to allow it (and pin a revision for a Hub id)",
            )
        if cfg.is_local and not cfg.is_explicit_path:
            raise field_error(
                "MolmoConfig",
                "model_id",
                cfg.model_id,
                "names both a Hub id and a folder under the working directory; write ./<folder> for the "
                "folder or run elsewhere for the Hub model",
            )
        if not cfg.is_local and (cfg.revision is None or not _COMMIT_RE.match(cfg.revision)):
            raise field_error(
                "MolmoConfig",
                "revision",
                cfg.revision,
                "pin the model revision to a full 40-hex-digit commit hash (branch names can move)",
            )

    def _load(self) -> None:
        cfg = self.config
        try:
            import torch
            from transformers import AutoModelForCausalLM, AutoProcessor
        except ImportError as exc:
            raise ImpedanceDiffusionError(
                "the Molmo reader needs the [vlm] extra: pip install 'impedance-diffusion[vlm]'"
            ) from exc
        if cfg.device.startswith("cuda") and not torch.cuda.is_available():
            raise ImpedanceDiffusionError(
                f"the Molmo reader needs a CUDA GPU ({cfg.model_id} is 4-bit quantised); none is available"
            )
        kwargs: dict[str, Any] = {
            "trust_remote_code": True,
            "local_files_only": not cfg.allow_download,
            "torch_dtype": "auto",
            "device_map": cfg.device,
        }
        if not cfg.is_local:
            kwargs["revision"] = cfg.revision
        if cfg.cache_dir is not None:
            kwargs["cache_dir"] = cfg.cache_dir
        start = time.perf_counter()
        try:
            self._processor = AutoProcessor.from_pretrained(cfg.model_id, **kwargs)
            self._model = AutoModelForCausalLM.from_pretrained(cfg.model_id, **kwargs)
        except (OSError, ValueError) as exc:
            model = short_repr(cfg.model_id, 60)
            hint = (
                f"download it once with `huggingface-cli download {cfg.model_id} --revision {cfg.revision}` "
                "or pass allow_download=True"
                if not cfg.allow_download and not cfg.is_local
                else f"{type(exc).__name__} (details at debug level)"
            )
            logger.debug("loading %s failed: %s", model, short_repr(str(exc), 300))
            raise ImpedanceDiffusionError(
                f"cannot load {model} (revision {cfg.revision}) from the local files: {hint}"
            ) from None
        self._model.eval()
        logger.info("loaded %s in %.1f s", cfg.model_id, time.perf_counter() - start)

    def _model_generate(self, image: Any, prompt: str) -> str:
        import torch
        from transformers import GenerationConfig

        if self._model is None:
            self._load()
        inputs = self._processor.process(images=[image], text=prompt)
        inputs = {k: v.to(self._model.device).unsqueeze(0) for k, v in inputs.items()}
        if "images" in inputs and inputs["images"].is_floating_point():
            inputs["images"] = inputs["images"].to(self._model.dtype)
        generation = GenerationConfig(max_new_tokens=self.config.max_new_tokens, stop_strings="<|endoftext|>")
        with torch.inference_mode():
            output = self._model.generate_from_batch(inputs, generation, tokenizer=self._processor.tokenizer)
        tokens = output[0, inputs["input_ids"].size(1) :]
        return self._processor.tokenizer.decode(tokens, skip_special_tokens=True).strip()

    def _ask(self, image: Any, prompt: str) -> str:
        start = time.perf_counter()
        answer = (self._generate or self._model_generate)(image, prompt)
        if not isinstance(answer, str):
            raise ImpedanceDiffusionError(f"the Molmo generator returned {type(answer).__name__}, not text")
        logger.debug("molmo answered in %.2f s: %r", time.perf_counter() - start, answer[:200])
        return answer

    def read(self, image: np.ndarray) -> SceneDescription:
        """Read an RGB uint8 image of shape (H, W, 3).

        Returns:
            A :class:`SceneDescription` whose objects carry the pointed positions in pixels (``x_m``/``y_m``
            None) and whose ``free_text`` is the description (pointing tags replaced by their labels).
        """
        from PIL import Image

        image = check_image(image, "MolmoReader.read")
        height, width = image.shape[:2]
        pil = Image.fromarray(image, mode="RGB")
        start = time.perf_counter()
        answers: dict[str, str] = {}
        if self.config.mode in ("both", "describe"):
            answers["describe"] = self._ask(pil, self.config.describe_prompt)
        if self.config.mode in ("both", "point"):
            answers["point"] = self._ask(pil, self.config.point_prompt)
        objects = parse_molmo_points(answers.get("point", ""), width, height)
        if "describe" in answers:
            objects += parse_molmo_points(answers["describe"], width, height) if not objects else []
            free_text = strip_point_tags(answers["describe"])
        else:
            free_text = strip_point_tags(answers["point"])
        raw = "\n\n".join(f"[{k}] {v}" for k, v in answers.items())
        return SceneDescription(
            objects=tuple(objects),
            free_text=free_text,
            reader=self.name,
            image_size=(width, height),
            raw_response=raw,
            info={
                "model_id": self.config.model_id,
                "revision": self.config.revision,
                "inference_s": round(time.perf_counter() - start, 3),
            },
        )
