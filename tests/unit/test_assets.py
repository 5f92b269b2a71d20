"""Packaged files through importlib.resources, and the benchmark folder lookup (argument, then env variable)."""

from __future__ import annotations

import pytest
import yaml

from impedance_diffusion import assets
from impedance_diffusion.errors import InputError
from impedance_diffusion.planning.benchmarks import (
    BENCHMARKS_ENV_VAR,
    locate_benchmarks_dir,
    require_benchmarks_dir,
)

from ..conftest import PAPER_SCENARIOS, REPO

PACKAGE_DIR = REPO / "src" / "impedance_diffusion"


def test_paper_scenarios_live_in_the_package_and_the_root_path_links_there():
    folder = assets.paper_scenarios_dir()
    assert folder == PACKAGE_DIR / "scenarios" / "paper"
    entries = yaml.safe_load(assets.paper_scenarios_index().read_text())["configurations"]
    assert len(entries) == 20
    assert sorted(p.name for p in folder.glob("e*.yaml")) == sorted(e["file"] for e in entries)
    assert assets.demo_scenario() == folder / "e6_a.yaml" and assets.demo_scenario().is_file()
    assert PAPER_SCENARIOS.resolve() == folder.resolve()


def test_resources_and_paths_agree():
    index = assets.paper_scenarios_resource() / "index.yaml"
    assert index.read_text() == assets.paper_scenarios_index().read_text()
    assert assets.checkpoint_dir("topview") == assets.TOPVIEW_CHECKPOINT
    assert (assets.checkpoint_resource("detector") / "config.json").is_file()
    assert (assets.DETECTOR_CHECKPOINT / "model.safetensors").is_file()
    db = assets.data_file("impedance_database.yaml")
    assert db.is_file() and db.read_bytes() == assets.data_file_resource(db.name).read_bytes()


def test_no_library_module_resolves_paths_from_its_own_file():
    offenders = [
        str(p.relative_to(PACKAGE_DIR))
        for p in sorted(PACKAGE_DIR.rglob("*.py"))
        if "__file__" in p.read_text(encoding="utf-8")
    ]
    assert offenders == []


def test_benchmarks_dir_argument_then_environment(tmp_path, monkeypatch):
    monkeypatch.delenv(BENCHMARKS_ENV_VAR, raising=False)
    assert locate_benchmarks_dir() is None
    with pytest.raises(InputError, match=BENCHMARKS_ENV_VAR):
        require_benchmarks_dir()
    (tmp_path / "env").mkdir()
    (tmp_path / "arg").mkdir()
    monkeypatch.setenv(BENCHMARKS_ENV_VAR, str(tmp_path / "env"))
    assert require_benchmarks_dir() == (tmp_path / "env").resolve()
    assert require_benchmarks_dir(tmp_path / "arg") == (tmp_path / "arg").resolve()
    with pytest.raises(InputError, match="not found: .*missing"):
        require_benchmarks_dir(tmp_path / "missing")
    monkeypatch.setenv(BENCHMARKS_ENV_VAR, str(tmp_path / "gone"))
    assert locate_benchmarks_dir() is None
    with pytest.raises(InputError, match="gone"):
        require_benchmarks_dir()
