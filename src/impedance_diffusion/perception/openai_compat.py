"""Scene reader for any OpenAI-compatible chat-completions endpoint (vLLM, llama.cpp, Ollama, hosted APIs).

The image is sent as a base64 PNG/JPEG data URL in one ``POST {base_url}/chat/completions`` request made
with the standard library (:mod:`~impedance_diffusion.perception.safe_http`): no redirect is followed (the
request carries the API key), the key goes over plain ``http://`` to loopback only, the request has a total
deadline and the response is read up to a size limit. Every failure (HTTP status, redirect, timeout, refused
connection, oversized or malformed reply) raises :class:`~impedance_diffusion.errors.ImpedanceDiffusionError`
with a one-line reason that never quotes what the server sent (it may echo the key). The answer may be JSON
(asked for by the default prompt), Molmo-style pointing tags or free text: all are parsed tolerantly.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import os
import re
import time
from dataclasses import dataclass, field, replace
from typing import Any
from urllib.parse import urlparse

import numpy as np

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, field_error, short_repr
from impedance_diffusion.perception.base import PAPER_PROMPT, SceneDescription, check_image
from impedance_diffusion.perception.parsing import parse_vlm_answer
from impedance_diffusion.perception.safe_http import describe_endpoint, post_bytes
from impedance_diffusion.validation import (
    check_choice,
    check_fields,
    check_int,
    check_optional,
    check_range,
    check_str,
)

logger = logging.getLogger(__name__)

_TOKEN_RE = re.compile(r"^[\x21-\x7e]+$")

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
        timeout_s: total deadline of one request (connect, send, wait, read the reply), seconds (> 0).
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
        check_fields(self, check_str, ("model", "prompt"))
        check_fields(self, check_range, ("timeout_s",), 0.0, 3600.0, low_open=True)
        check_fields(self, check_int, ("max_response_bytes", "max_tokens"), 1)
        check_fields(self, check_range, ("temperature",), 0.0, 2.0)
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
    except (KeyError, IndexError, TypeError):
        shape = f"keys {sorted(reply)[:5]}" if isinstance(reply, dict) else f"a {type(reply).__name__}"
        raise ImpedanceDiffusionError(
            f"the VLM reply has no choices[0].message.content (got {short_repr(shape, 60)})"
        ) from None
    if isinstance(content, list):
        parts = [p.get("text") for p in content if isinstance(p, dict)]
        content = "".join(p for p in parts if isinstance(p, str))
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
        """The bearer token (from the config or ``api_key_env``), checked to fit an HTTP header.

        Raises:
            ConfigError: the token holds characters an HTTP header cannot carry (the token is not shown).
        """
        key = self.config.api_key or None
        if key is None and self.config.api_key_env:
            key = os.environ.get(self.config.api_key_env) or None
        if key is not None and not _TOKEN_RE.match(key):
            source = f"${self.config.api_key_env}" if not self.config.api_key else "api_key"
            raise ConfigError(
                f"OpenAICompatConfig: the API key ({source}) holds spaces, control or non-ASCII characters"
            )
        return key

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
        raw = post_bytes(
            cfg.endpoint,
            json.dumps(body).encode("utf-8"),
            headers,
            timeout_s=cfg.timeout_s,
            max_response_bytes=cfg.max_response_bytes,
            secret=key,
            what="VLM endpoint",
        )
        try:
            return json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            where = f"VLM endpoint {describe_endpoint(cfg.endpoint)}"
            raise ImpedanceDiffusionError(
                f"{where} sent a reply that is not JSON ({len(raw)} bytes)"
            ) from None

    def read(self, image: np.ndarray) -> SceneDescription:
        """Send an RGB uint8 (H, W, 3) image and parse the answer.

        Returns:
            A :class:`SceneDescription`; objects whose positions the model gave are placed in pixels of the
            original image, names without a position go to ``free_text``.

        Raises:
            ImpedanceDiffusionError: HTTP error or redirect, deadline passed, unreachable server, API key over
                plain http to a non-loopback host, oversized or malformed reply.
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
        try:
            answer = parse_vlm_answer(text, sent_w, sent_h, cfg.coordinates)
        except RecursionError:
            raise ImpedanceDiffusionError("the VLM answer is nested too deeply to read") from None
        objects = answer.objects
        if scale != 1.0:
            sx, sy = width / sent_w, height / sent_h
            objects = tuple(
                replace(o, u_px=(o.u_px + 0.5) * sx - 0.5, v_px=(o.v_px + 0.5) * sy - 0.5) for o in objects
            )
        logger.info(
            "%s answered in %.2f s with %d placed objects",
            describe_endpoint(cfg.endpoint),
            elapsed,
            len(objects),
        )
        return SceneDescription(
            objects=objects,
            free_text=answer.free_text,
            reader=self.name,
            image_size=(width, height),
            raw_response=text,
            info={"model": cfg.model, "endpoint": cfg.endpoint, "inference_s": round(elapsed, 3)},
        )
