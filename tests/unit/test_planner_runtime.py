"""The diffusion planner's runtime: threads, backends (torch, ONNX Runtime), and the CLI's repeated queries."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.planning.diffusion.config import SamplerConfig
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.diffusion.runtime import (
    RuntimeConfig,
    default_threads,
    make_denoiser,
    onnx_runtime_available,
    weights_digest,
)

from ..conftest import TINY_MODEL_CONFIG as TINY

SAMPLER = SamplerConfig(num_steps=3, num_candidates=2)


@pytest.fixture(scope="module")
def model() -> TopViewDiffusionModel:
    return TopViewDiffusionModel.from_config(TINY, seed=3).eval()


def _image() -> np.ndarray:
    img = np.full((16, 16, 3), 200, np.uint8)
    img[3:13, 7:9] = 20
    return img


@pytest.mark.parametrize(
    ("field", "value"), [("threads", 0), ("threads", 1.5), ("backend", "tensorrt"), ("threads", True)]
)
def test_runtime_config_names_the_bad_field(field, value):
    with pytest.raises(ConfigError, match=field):
        RuntimeConfig(**{field: value})


def test_default_threads_follows_omp_num_threads_and_never_oversubscribes(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default_threads() == 3
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setattr("os.getloadavg", lambda: (50.0, 50.0, 50.0))
    assert default_threads() == 1  # a saturated machine: one thread
    monkeypatch.setattr("os.getloadavg", lambda: (0.0, 0.0, 0.0))
    monkeypatch.setattr("os.sched_getaffinity", lambda _pid: set(range(16)))
    assert default_threads() == 2  # an idle machine: at most 2
    monkeypatch.setattr("os.sched_getaffinity", lambda _pid: {0})
    assert default_threads() == 1


def test_torch_runtime_plans_exactly_as_without_runtime(model):
    before = torch.get_num_threads()
    try:
        plain = DiffusionPlanner(model, SAMPLER).plan(_image(), (2, 8), (13, 8))
        tuned = DiffusionPlanner(model, SAMPLER, runtime=RuntimeConfig(threads=1, backend="torch"))
        assert torch.get_num_threads() == 1
        got = tuned.plan(_image(), (2, 8), (13, 8))
    finally:
        torch.set_num_threads(before)
    np.testing.assert_allclose(got.path_px, plain.path_px, atol=1e-5)
    assert got.info["candidate_scores"] == pytest.approx(plain.info["candidate_scores"], abs=1e-5)


def test_channels_last_keeps_the_network_output(model):
    x = torch.randn(2, 3, 16, 16), torch.rand(2, 3, 16, 16), torch.full((2,), 40), torch.rand(2, 2, 16, 16)
    with torch.no_grad():
        ref = model(*x)
        copy = TopViewDiffusionModel.from_config(TINY, seed=3).eval()
        out = make_denoiser(copy, RuntimeConfig(backend="torch", channels_last=True), 1)(*x)
    torch.testing.assert_close(out, ref, atol=1e-5, rtol=0)


def test_weights_digest_changes_with_the_weights(model):
    other = TopViewDiffusionModel.from_config(TINY, seed=4)
    assert weights_digest(model) == weights_digest(TopViewDiffusionModel.from_config(TINY, seed=3))
    assert weights_digest(model) != weights_digest(other)


def test_onnx_backend_without_onnxruntime_is_one_config_error_and_auto_falls_back(model, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime now raises ImportError
    assert not onnx_runtime_available()
    with pytest.raises(ConfigError, match=r"backend 'onnx' is unavailable.*\[onnx\] extra"):
        DiffusionPlanner(model, SAMPLER, runtime=RuntimeConfig(threads=1, backend="onnx"))
    auto = DiffusionPlanner(model, SAMPLER, runtime=RuntimeConfig(threads=1, backend="auto"))
    assert auto._denoiser is auto.model


def test_onnx_backend_matches_torch(model, tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path))
    plain = DiffusionPlanner(model, SAMPLER).plan(_image(), (2, 8), (13, 8))
    onnx = DiffusionPlanner(model, SAMPLER, runtime=RuntimeConfig(threads=1, backend="onnx"))
    assert list((tmp_path / "onnx").glob("topview_*.onnx"))
    got = onnx.plan(_image(), (2, 8), (13, 8))
    np.testing.assert_allclose(got.path_px, plain.path_px, atol=1e-3)
    again = DiffusionPlanner(
        model, SAMPLER, runtime=RuntimeConfig(threads=1, backend="onnx")
    )  # from the cache
    np.testing.assert_array_equal(again.plan(_image(), (2, 8), (13, 8)).path_px, got.path_px)


def _tiny_checkpoint(model, tmp_path):
    folder = tmp_path / "ckpt"
    model.save_pretrained(folder, SAMPLER)
    from PIL import Image

    Image.fromarray(_image()).save(tmp_path / "img.png")
    return folder


def test_plan_cli_answers_several_pairs_with_one_model(model, tmp_path):
    from impedance_diffusion.cli.main import main

    ckpt = _tiny_checkpoint(model, tmp_path)
    out = tmp_path / "out"
    args = ["plan", "--image", str(tmp_path / "img.png"), "--checkpoint", str(ckpt), "--out", str(out)]
    args += ["--start", "2,8", "--goal", "13,8", "--start", "2,2", "--goal", "13,13", "--threads", "1"]
    args += ["--backend", "torch"]
    before = torch.get_num_threads()
    try:
        code = main(args)
    finally:
        torch.set_num_threads(before)
    summary = json.loads((out / "plans.json").read_text())["plans"]
    assert code in (0, 1) and len(summary) == 2
    assert [s["start_px"] for s in summary] == [[2.0, 8.0], [2.0, 2.0]]
    for i in range(2):
        assert (out / f"pair_{i:03d}" / "path.csv").is_file()
    single = DiffusionPlanner.from_pretrained(ckpt).plan(_image(), (2, 2), (13, 13))
    rows = np.loadtxt(out / "pair_001" / "path.csv", delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(rows[:, 3:5], single.path_px, atol=1e-3)


def test_plan_cli_refuses_unpaired_starts_and_goals(model, tmp_path, capsys):
    from impedance_diffusion.cli.main import main

    ckpt = _tiny_checkpoint(model, tmp_path)
    args = [
        "plan",
        "--image",
        str(tmp_path / "img.png"),
        "--checkpoint",
        str(ckpt),
        "--out",
        str(tmp_path / "o"),
    ]
    assert main([*args, "--start", "2,8", "--goal", "13,8", "--start", "2,2"]) == 2
    assert "in pairs" in capsys.readouterr().err
    assert main([*args, "--start", "2,8", "--goal", "13,8", "--threads", "0"]) == 2


def test_cli_imports_only_the_named_verb_and_maps_every_verb():
    from impedance_diffusion.cli.main import VERB_MODULE_OF, build_parser

    full = build_parser()
    verbs = next(a for a in full._actions if a.dest == "verb").choices
    assert set(verbs) == set(VERB_MODULE_OF)
    code = (
        "import sys; from impedance_diffusion.cli.main import build_parser; build_parser(['plan', '--help']); "
        "print(sorted(m for m in sys.modules if m.startswith('impedance_diffusion.cli.')))"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "impedance_diffusion.cli.plan" in loaded
    for other in ("fly", "rag", "demo", "export", "run", "train"):
        assert f"impedance_diffusion.cli.{other}'" not in loaded


def test_cached_export_loads_without_building_the_network(model, tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from impedance_diffusion.planning.diffusion.runtime import OnnxDenoiser

    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))
    ckpt = _tiny_checkpoint(model, tmp_path)
    runtime = RuntimeConfig(threads=1, backend="auto")
    first = DiffusionPlanner.from_pretrained(ckpt, runtime=runtime)  # exports
    assert isinstance(first.model, TopViewDiffusionModel) and isinstance(first._denoiser, OnnxDenoiser)
    second = DiffusionPlanner.from_pretrained(ckpt, runtime=runtime)  # from the cache, no torch network
    assert isinstance(second.model, OnnxDenoiser)
    a, b = (p.plan(_image(), (2, 8), (13, 8)) for p in (first, second))
    np.testing.assert_array_equal(a.path_px, b.path_px)
