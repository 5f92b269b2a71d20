"""The built wheel works on its own: every file the package reads ships inside it.

Builds the wheel and the sdist from a copy of the sources (no repository around it), installs the wheel into a
fresh venv the way the Makefile installs (pip upgraded, the CPU build of torch first, then the package with its
dependencies from the package index), and runs ``impdiff demo`` and ``impdiff eval rag`` from an unrelated folder.
Slow (minutes on a cold pip cache): excluded from the default run, run by ``make test-wheel``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

from ..conftest import REPO

pytestmark = pytest.mark.wheel

TORCH_REQUIREMENT = "torch==2.13.0"  # as in the Makefile: the CPU build, before anything can pull another one
SOURCES = ("src", "pyproject.toml", "README.md", "LICENSE")
PACKAGE_DIR = REPO / "src" / "impedance_diffusion"
DEMO_OUTPUTS = (
    "scene.png",
    "perception.json",
    "overlay.png",
    "path.csv",
    "plan.json",
    "trajectory.csv",
    "metrics.json",
    "top_view.png",
    "time_series.png",
    "flight.gif",
)


def _packaged_files() -> list[str]:
    """Package-relative names of the non-code files the package reads: scenarios, checkpoints, data files."""
    names = [
        p.relative_to(PACKAGE_DIR).as_posix()
        for sub in ("scenarios", "checkpoints", "data_files")
        for p in (PACKAGE_DIR / sub).rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".py", ".pyc")
    ]
    return sorted(names)


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout_s: float) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )
    if proc.returncode != 0:
        tail = (proc.stdout + proc.stderr)[-4000:]
        pytest.fail(f"{' '.join(cmd)} exited {proc.returncode}:\n{tail}")
    return proc


def _clean_env(**extra: str) -> dict[str, str]:
    """The caller's environment without anything that would let the source tree or the dev venv leak in."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    """The wheel and the sdist, built offline from a bare copy of the sources."""
    root = tmp_path_factory.mktemp("build")
    source = root / "source"
    source.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in SOURCES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, source / name, ignore=ignore)
        else:
            shutil.copy2(src, source / name)
    dist = root / "dist"
    env = _clean_env()
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(dist),
            ".",
        ],
        source,
        env,
        600,
    )
    _run(
        [sys.executable, "-c", f"from setuptools import build_meta; build_meta.build_sdist({str(dist)!r})"],
        source,
        env,
        600,
    )
    (wheel,) = dist.glob("*.whl")
    (sdist,) = dist.glob("*.tar.gz")
    return {"wheel": wheel, "sdist": sdist}


def test_wheel_and_sdist_hold_scenarios_checkpoints_and_data_files(dists):
    wanted = _packaged_files()
    assert sum(n.startswith("scenarios/paper/") for n in wanted) == 21  # 20 configurations + index.yaml
    assert {"checkpoints/topview/config.json", "checkpoints/detector/model.safetensors"} <= set(wanted)
    with zipfile.ZipFile(dists["wheel"]) as wheel:
        in_wheel = set(wheel.namelist())
    assert [n for n in wanted if f"impedance_diffusion/{n}" not in in_wheel] == []
    with tarfile.open(dists["sdist"]) as sdist:
        in_sdist = {m.name.split("/", 1)[1] for m in sdist.getmembers() if "/" in m.name}
    assert [n for n in wanted if f"src/impedance_diffusion/{n}" not in in_sdist] == []


def test_installed_wheel_runs_demo_and_rag_eval_from_an_unrelated_folder(dists, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    bin_dir = venv / "bin"
    env = _clean_env(
        PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        HF_HUB_OFFLINE="1",
        TRANSFORMERS_OFFLINE="1",
        OMP_NUM_THREADS="1",
        MPLBACKEND="Agg",
        IMPDIFF_CACHE_DIR=str(tmp_path / "cache"),
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    pip = [str(bin_dir / "python"), "-m", "pip", "install", "--quiet"]
    _run([*pip, "--upgrade", "pip"], work, env, 600)
    _run([*pip, TORCH_REQUIREMENT], work, env, 900)
    _run([*pip, str(dists["wheel"])], work, env, 1800)

    where = _run(
        [str(bin_dir / "python"), "-c", "import impedance_diffusion as p; print(p.__file__)"], work, env, 120
    )
    installed = Path(where.stdout.strip()).resolve()
    assert installed.is_relative_to(venv.resolve()), installed

    out = work / "demo"
    _run([str(bin_dir / "impdiff"), "demo", "--out", str(out)], work, env, 1200)
    assert [n for n in DEMO_OUTPUTS if not (out / n).is_file()] == []
    assert json.loads((out / "metrics.json").read_text())["success"] is True

    result = work / "rag.json"
    _run([str(bin_dir / "impdiff"), "eval", "rag", "--out", str(result)], work, env, 1800)
    scores = json.loads(result.read_text())
    assert len(scores["configs"]) == 20
    assert 0.0 <= scores["config_accuracy"] <= 1.0
