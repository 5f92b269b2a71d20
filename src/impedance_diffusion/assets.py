"""Files shipped inside the package, found through :mod:`importlib.resources`.

Everything the package reads at run time lives under the package itself (``impedance_diffusion/``) and ships
as package data, so the same lookups work from a source checkout, an editable install and an installed wheel:

- ``scenarios/paper/``: the paper's 20 scenario configurations (E1-E8) and their ``index.yaml``;
- ``checkpoints/<name>/``: the trained checkpoints (``topview``: Diffusion Planner 1, ``detector``: the
  embedded obstacle detector);
- ``data_files/``: the default impedance database and the retrieval evaluation queries.

The ``*_resource`` functions return :class:`importlib.resources.abc.Traversable` handles (read them with
``read_text`` / ``open``). Code that needs a real filesystem path (``from_pretrained``, ``load_scenario``,
argparse defaults) uses :func:`as_path` or the path functions and constants below.
"""

from __future__ import annotations

import atexit
import contextlib
from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path

from impedance_diffusion.errors import InputError

PACKAGE = "impedance_diffusion"
#: Folder of the paper scenarios, relative to the package.
PAPER_SCENARIOS_SUBDIR = "scenarios/paper"
#: The scenario ``impdiff demo`` flies by default (the paper's E6).
DEMO_SCENARIO_NAME = "e6_a.yaml"

_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def package_resource(relative: str = "") -> Traversable:
    """A file or folder inside the package.

    Args:
        relative: ``/``-separated path relative to the package folder; empty for the package itself.

    Returns:
        The resource handle (it may not exist; check ``is_file()`` / ``is_dir()``).
    """
    node = files(PACKAGE)
    for part in (p for p in relative.split("/") if p):
        node = node / part
    return node


def as_path(resource: Traversable) -> Path:
    """A real filesystem path for a packaged resource, valid until the interpreter exits.

    For a package installed as plain files (wheel, editable install or source tree) this is the resource's
    own path, returned whether or not it exists (the reader reports a missing file with its path); for a
    package imported from an archive the resource is extracted to a temporary location removed at exit.

    Raises:
        InputError: when an archived resource cannot be extracted (it does not exist).
    """
    try:
        return Path(_extracted.enter_context(as_file(resource)))
    except OSError as exc:
        raise InputError(f"packaged file not found: {resource} ({exc})") from None


def paper_scenarios_resource() -> Traversable:
    """The folder of the paper's scenario YAML files (``scenarios/paper``)."""
    return package_resource(PAPER_SCENARIOS_SUBDIR)


def paper_scenarios_dir() -> Path:
    """Filesystem path of the paper's scenario folder (holds ``index.yaml`` and ``e1_a.yaml`` ... ``e8_c.yaml``)."""
    return as_path(paper_scenarios_resource())


def paper_scenarios_index() -> Path:
    """Filesystem path of ``scenarios/paper/index.yaml`` (the 20 configurations: file, type, description)."""
    return as_path(paper_scenarios_resource() / "index.yaml")


def demo_scenario() -> Path:
    """Filesystem path of the scenario ``impdiff demo`` flies by default (``scenarios/paper/e6_a.yaml``)."""
    return as_path(paper_scenarios_resource() / DEMO_SCENARIO_NAME)


def checkpoint_resource(name: str) -> Traversable:
    """The shipped checkpoint folder ``checkpoints/<name>`` (``config.json`` + ``model.safetensors`` ...)."""
    return package_resource(f"checkpoints/{name}")


def checkpoint_dir(name: str) -> Path:
    """Filesystem path of the shipped checkpoint folder ``checkpoints/<name>``, for ``from_pretrained``."""
    return as_path(checkpoint_resource(name))


def data_file_resource(name: str) -> Traversable:
    """The packaged data file ``data_files/<name>`` (e.g. ``impedance_database.yaml``)."""
    return package_resource(f"data_files/{name}")


def data_file(name: str) -> Path:
    """Filesystem path of the packaged data file ``data_files/<name>``."""
    return as_path(data_file_resource(name))


#: The shipped top-view diffusion planner (Diffusion Planner 1).
TOPVIEW_CHECKPOINT = checkpoint_dir("topview")
#: The shipped embedded obstacle detector.
DETECTOR_CHECKPOINT = checkpoint_dir("detector")
#: The shipped footprint segmenter.
FOOTPRINT_CHECKPOINT = checkpoint_dir("footprints")
#: The shipped crop classifier.
CROP_CLASSIFIER_CHECKPOINT = checkpoint_dir("crop_classifier")
