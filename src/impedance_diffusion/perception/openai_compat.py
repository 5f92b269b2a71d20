"""Scene reader for any OpenAI-compatible chat-completions endpoint (vLLM, llama.cpp, Ollama, hosted APIs).

The image is sent as a base64 PNG/JPEG data URL in one ``POST {base_url}/chat/completions`` request made
with the standard library (``urllib``). The request has a timeout, the response is read up to a size
limit, and every failure (HTTP status, timeout, refused connection, oversized or malformed reply) raises
:class:`~impedance_diffusion.errors.ImpedanceDiffusionError` with a one-line reason. The answer may be JSON
(asked for by the default prompt), Molmo-style pointing tags or free text: all are parsed tolerantly.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import os
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field, replace
from typing import Any
from urllib.parse import urlparse

import numpy as np

from impedance_diffusion.errors import ImpedanceDiffusionError, field_error
from impedance_diffusion.perception.base import PAPER_PROMPT, SceneDescription, check_image
from impedance_diffusion.perception.parsing import parse_vlm_answer
from impedance_diffusion.validation import (
    check_choice,
    check_int,
    check_optional,
    check_positive,
    check_range,
    check_str,
    set_checked,
)

logger = logging.getLogger(__name__)

JSON_PROMPT = (
    f"{PAPER_PROMPT} Answer with JSON only, in the form "
    '{"description": "<one sentence>", "obstacles": [{"name": "<what it is>", "x": <0-100>, "y": <0-100>}]} '
    "where x and y give the centre of each obstacle in percent of the image width and height "
    "(0,0 is the top left corner)."
)


@dataclass(frozen=True)
class OpenAICompatConfig:
    """Settings of the OpenAI-compatible reader.

    Attributes:
        base_url: server root or API root (``http://localhost:8000`` or ``http://localhost:8000/v1``).
        model: model name the server expects.
        api_key: bearer token; never printed. None reads ``api_key_env`` (if set) or sends no token.
        api_key_env: name of an environment variable holding the token (read at request time).
        timeout_s: socket timeout of the request, seconds (> 0).
        max_response_bytes: read at most this many bytes of the reply; a longer reply is an error.
        max_tokens: generation budget sent to the server.
        temperature: sampling temperature sent to the server (0 for repeatable answers).
        prompt: the prompt; the default asks for JSON with positions in percent.
        coordinates: unit of positions in JSON answers: ``"percent"``, ``"normalized"`` or ``"pixels"``.
        image_format: ``"png"`` or ``"jpeg"``.
        max_image_side_px: downscale the image so its longer side is at most this (None: send as is).
    """

    base_url: str
    model: str
    api_key: str | None = field(default=None, repr=False)
    api_key_env: str | None = None
    timeout_s: float = 60.0
    max_response_bytes: int = 2_000_000
    max_tokens: int = 512
    temperature: float = 0.0
    prompt: str = JSON_PROMPT
    coordinates: str = "percent"
    image_format: str = "png"
    max_image_side_px: int | None = 1024

    def __post_init__(self) -> None:
        src = "OpenAICompatConfig"
        parsed = urlparse(self.base_url if isinstance(self.base_url, str) else "")
        if parsed.scheme not in ("http", "https") or not parsed.netloc:
            raise field_error(src, "base_url", self.base_url, "must be an http:// or https:// URL")
        for name in ("model", "prompt"):
            check_str(src, name, getattr(self, name))
        set_checked(self, "timeout_s", check_positive(src, "timeout_s", self.timeout_s))
        for name in ("max_response_bytes", "max_tokens"):
            check_int(src, name, getattr(self, name), 1)
        set_checked(self, "temperature", check_range(src, "temperature", self.temperature, 0.0, 2.0))
        check_choice(src, "coordinates", self.coordinates, ("percent", "normalized", "pixels"))
        check_choice(src, "image_format", self.image_format, ("png", "jpeg"))
        check_optional(check_int, src, "max_image_side_px", self.max_image_side_px, 16)

    @property
    def endpoint(self) -> str:
        """The chat-completions URL."""
        root = self.base_url.rstrip("/")
        return f"{root}/chat/completions" if root.endswith("/v1") else f"{root}/v1/chat/completions"


def encode_image(
    image: np.ndarray, image_format: str = "png", max_side_px: int | None = None
) -> tuple[str, float]:
    """Encode an (H, W, 3) uint8 image as a data URL.

    Returns:
        ``(data_url, scale)`` where ``scale`` = sent size / original size (1.0 when not downscaled).
    """
    from PIL import Image

    pil = Image.fromarray(image, mode="RGB")
    scale = 1.0
    if max_side_px is not None and max(pil.size) > max_side_px:
        scale = max_side_px / max(pil.size)
        pil = pil.resize(
            (max(1, round(pil.width * scale)), max(1, round(pil.height * scale))), Image.BILINEAR
        )
    buffer = io.BytesIO()
    pil.save(buffer, format="PNG" if image_format == "png" else "JPEG", quality=90)
    mime = "image/png" if image_format == "png" else "image/jpeg"
    return f"data:{mime};base64,{base64.b64encode(buffer.getvalue()).decode('ascii')}", scale


def message_text(reply: Any) -> str:
    """The assistant text of a chat-completions reply (string content or a list of text parts).

    Raises:
        ImpedanceDiffusionError: the reply has no ``choices[0].message.content``.
    """
    try:
        content = reply["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError) as exc:
        snippet = json.dumps(reply)[:200] if not isinstance(reply, bytes) else repr(reply[:200])
        raise ImpedanceDiffusionError(f"the VLM reply has no choices[0].message.content: {snippet}") from exc
    if isinstance(content, list):
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if not isinstance(content, str):
        raise ImpedanceDiffusionError(f"the VLM reply content is {type(content).__name__}, not text")
    return content


class OpenAICompatReader:
    """Scene reader over an OpenAI-compatible ``/v1/chat/completions`` endpoint.

    Args:
        config: endpoint, model and limits.
    """

    name = "openai"

    def __init__(self, config: OpenAICompatConfig) -> None:
        self.config = config

    def _api_key(self) -> str | None:
        if self.config.api_key:
            return self.config.api_key
        if self.config.api_key_env:
            return os.environ.get(self.config.api_key_env) or None
        return None

    def request_body(self, data_url: str) -> dict[str, Any]:
        """The JSON body sent for one image (exposed for inspection and tests)."""
        cfg = self.config
        return {
            "model": cfg.model,
            "messages": [
                {
                    "role": "user",
                    "content": [
                        {"type": "text", "text": cfg.prompt},
                        {"type": "image_url", "image_url": {"url": data_url}},
                    ],
                }
            ],
            "max_tokens": cfg.max_tokens,
            "temperature": cfg.temperature,
        }

    def _post(self, body: dict[str, Any]) -> Any:
        cfg = self.config
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if (key := self._api_key()) is not None:
            headers["Authorization"] = f"Bearer {key}"
        request = urllib.request.Request(
            cfg.endpoint, data=json.dumps(body).encode("utf-8"), headers=headers, method="POST"
        )
        where = f"VLM endpoint {cfg.endpoint}"
        try:
            with urllib.request.urlopen(request, timeout=cfg.timeout_s) as response:  # noqa: S310 - http(s) only
                raw = response.read(cfg.max_response_bytes + 1)
        except urllib.error.HTTPError as exc:
            detail = exc.read(500).decode("utf-8", "replace").strip().replace("\n", " ") if exc.fp else ""
            raise ImpedanceDiffusionError(
                f"{where} answered HTTP {exc.code} {exc.reason}: {detail[:200]}"
            ) from exc
        except TimeoutError as exc:
            raise ImpedanceDiffusionError(f"{where} did not answer within {cfg.timeout_s:g} s") from exc
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise ImpedanceDiffusionError(f"{where} did not answer within {cfg.timeout_s:g} s") from exc
            raise ImpedanceDiffusionError(f"cannot reach {where}: {exc.reason}") from exc
        except OSError as exc:
            raise ImpedanceDiffusionError(f"{where} failed: {exc}") from exc
        if len(raw) > cfg.max_response_bytes:
            raise ImpedanceDiffusionError(
                f"{where} sent more than max_response_bytes={cfg.max_response_bytes}"
            )
        try:
            return json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ImpedanceDiffusionError(f"{where} sent a reply that is not JSON: {raw[:120]!r}") from exc

    def read(self, image: np.ndarray) -> SceneDescription:
        """Send an RGB uint8 (H, W, 3) image and parse the answer.

        Returns:
            A :class:`SceneDescription`; objects whose positions the model gave are placed in pixels of the
            original image, names without a position go to ``free_text``.

        Raises:
            ImpedanceDiffusionError: HTTP error, timeout, unreachable server, oversized or malformed reply.
        """
        cfg = self.config
        image = check_image(image, "OpenAICompatReader.read")
        height, width = image.shape[:2]
        data_url, scale = encode_image(image, cfg.image_format, cfg.max_image_side_px)
        start = time.perf_counter()
        reply = self._post(self.request_body(data_url))
        elapsed = time.perf_counter() - start
        text = message_text(reply)
        # Pixel answers refer to the image as sent; percent answers do not depend on the size.
        sent_w, sent_h = (round(width * scale), round(height * scale)) if scale != 1.0 else (width, height)
        answer = parse_vlm_answer(text, sent_w, sent_h, cfg.coordinates)
        objects = answer.objects
        if scale != 1.0:
            sx, sy = width / sent_w, height / sent_h
            objects = tuple(
                replace(o, u_px=(o.u_px + 0.5) * sx - 0.5, v_px=(o.v_px + 0.5) * sy - 0.5) for o in objects
            )
        logger.info("%s answered in %.2f s with %d placed objects", cfg.endpoint, elapsed, len(objects))
        return SceneDescription(
            objects=objects,
            free_text=answer.free_text,
            reader=self.name,
            image_size=(width, height),
            raw_response=text,
            info={"model": cfg.model, "endpoint": cfg.endpoint, "inference_s": round(elapsed, 3)},
        )
