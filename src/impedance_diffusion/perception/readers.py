"""Build a scene reader by name: ``default`` (the embedded detector), ``molmo`` or ``openai``."""

from __future__ import annotations

from dataclasses import dataclass

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.perception.base import SceneReader

READER_NAMES = ("default", "molmo", "openai")


@dataclass(frozen=True)
class ReaderOptions:
    """Options of the non-default readers (see :mod:`perception.molmo` and :mod:`perception.openai_compat`)."""

    molmo_model_id: str | None = None
    molmo_revision: str | None = None
    trust_remote_code: bool = False
    allow_download: bool = False
    device: str = "cuda"
    openai_base_url: str | None = None
    openai_model: str | None = None
    openai_api_key_env: str | None = None
    timeout_s: float = 60.0


def make_reader(name: str, options: ReaderOptions | None = None) -> SceneReader:
    """The reader called ``name``; heavy parts are imported only when used."""
    options = options or ReaderOptions()
    if name == "default":
        from impedance_diffusion.perception.embedded import EmbeddedReader

        return EmbeddedReader.from_pretrained()
    if name == "molmo":
        from impedance_diffusion.perception.molmo import MolmoConfig, MolmoReader

        kwargs = {
            "revision": options.molmo_revision,
            "trust_remote_code": options.trust_remote_code,
            "allow_download": options.allow_download,
            "device": options.device,
        }
        if options.molmo_model_id:
            kwargs["model_id"] = options.molmo_model_id
        return MolmoReader(MolmoConfig(**kwargs))
    if name == "openai":
        from impedance_diffusion.perception.openai_compat import OpenAICompatConfig, OpenAICompatReader

        if not options.openai_base_url or not options.openai_model:
            raise ConfigError("reader 'openai': --base-url and --model are required")
        return OpenAICompatReader(
            OpenAICompatConfig(
                base_url=options.openai_base_url,
                model=options.openai_model,
                api_key_env=options.openai_api_key_env,
                timeout_s=options.timeout_s,
            )
        )
    raise ConfigError(f"reader: field 'name' = {short_repr(name)}: must be one of {list(READER_NAMES)}")
