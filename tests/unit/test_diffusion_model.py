"""Model configuration, checkpoint folders, and the DiffusionPlanner built on them."""

import json

import numpy as np
import pytest
import torch

from impedance_diffusion.errors import CheckpointError, ConfigError, InputError
from impedance_diffusion.planning.base import Plan, Planner
from impedance_diffusion.planning.diffusion.config import (
    DiffusionModelConfig,
    ExtractionConfig,
    SamplerConfig,
)
from impedance_diffusion.planning.diffusion.model import (
    CHECKPOINT_TYPE,
    TopViewDiffusionModel,
    sampler_defaults,
)
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner, to_rgb_uint8

from ..conftest import TINY_MODEL_CONFIG as TINY

TINY64 = DiffusionModelConfig(**{**TINY.to_dict(), "sample_size": 64})


pytestmark = pytest.mark.usefixtures("one_thread")


# --- configuration --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"block_out_channels": (16, 30)}, "norm_num_groups"),
        ({"block_out_channels": ()}, "block_out_channels"),
        ({"sample_size": 60}, "sample_size"),
        ({"layers_per_block": 0}, "layers_per_block"),
        ({"attention_levels": (True,)}, "attention_levels"),
        ({"beta_schedule": "cosine"}, "beta_schedule"),
        ({"trajectory_sigma_px": 0.0}, "trajectory_sigma_px"),
        ({"num_train_timesteps": 1}, "num_train_timesteps"),
    ],
)
def test_model_config_rejects(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        DiffusionModelConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"scheduler": "euler"}, "scheduler"),
        ({"num_steps": 0}, "num_steps"),
        ({"num_candidates": 0}, "num_candidates"),
        ({"eta": 2.0}, "eta"),
        ({"seed": -1}, "seed"),
    ],
)
def test_sampler_config_rejects(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SamplerConfig(**kwargs)


def test_extraction_config_rejects():
    with pytest.raises(ConfigError, match="smooth_window"):
        ExtractionConfig(smooth_window=4)
    with pytest.raises(ConfigError, match="eps"):
        ExtractionConfig(eps=1.0)


def test_config_round_trip_and_unknown_field():
    cfg = DiffusionModelConfig(attention_levels=(False, False, True, True), endpoint_condition=False)
    assert DiffusionModelConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert SamplerConfig.from_dict(SamplerConfig.reference().to_dict()).num_steps == 100
    with pytest.raises(ConfigError, match="colour"):
        DiffusionModelConfig.from_dict({"colour": 1})


def test_in_channels_and_forward_shape():
    assert DiffusionModelConfig().in_channels == 8
    assert DiffusionModelConfig(endpoint_condition=False).in_channels == 6
    model = TopViewDiffusionModel.from_config(TINY)
    x = torch.zeros(2, 3, 16, 16)
    out = model(x, x, torch.tensor([0, 99]), torch.zeros(2, 2, 16, 16))
    assert out.shape == (2, 3, 16, 16)
    with pytest.raises(ValueError, match="endpoints"):
        model(x, x, torch.tensor([0, 99]))
    plain = TopViewDiffusionModel.from_config(
        DiffusionModelConfig(**{**TINY.to_dict(), "endpoint_condition": False})
    )
    assert plain(x, x, torch.tensor([3, 4])).shape == (2, 3, 16, 16)


def test_default_model_has_no_attention_and_attention_is_configurable():
    names = [type(m).__name__ for m in TopViewDiffusionModel(DiffusionModelConfig()).modules()]
    assert "Attention" not in names
    cfg = DiffusionModelConfig(
        sample_size=16, block_out_channels=(8, 16), norm_num_groups=4, attention_levels=(False, True)
    )
    assert "Attention" in [type(m).__name__ for m in TopViewDiffusionModel(cfg).modules()]


def test_from_config_is_seeded_and_leaves_global_rng_alone():
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a, b = TopViewDiffusionModel.from_config(TINY, seed=5), TopViewDiffusionModel.from_config(TINY, seed=5)
    c = TopViewDiffusionModel.from_config(TINY, seed=6)
    assert torch.equal(torch.random.get_rng_state(), before)
    pa, pb, pc = (torch.cat([p.flatten() for p in m.parameters()]) for m in (a, b, c))
    assert torch.equal(pa, pb) and not torch.equal(pa, pc)


# --- checkpoints ----------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    model = TopViewDiffusionModel.from_config(TINY, seed=2)
    model.save_pretrained(tmp_path / "ckpt", sampler=SamplerConfig(num_steps=7), extra={"global_step": 3})
    meta = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert meta["type"] == CHECKPOINT_TYPE and meta["format_version"] == 2
    assert meta["model"]["block_out_channels"] == [8, 16] and meta["extra"] == {"global_step": 3}
    weights = tmp_path / "ckpt" / "unet" / "diffusion_pytorch_model.safetensors"
    assert weights.read_bytes()[:1] != b"\x80"  # not a pickle
    loaded = TopViewDiffusionModel.from_pretrained(tmp_path / "ckpt")
    assert loaded.config == TINY and sampler_defaults(tmp_path / "ckpt").num_steps == 7
    x = torch.randn(1, 3, 16, 16, generator=torch.Generator().manual_seed(0))
    t, e = torch.tensor([50]), torch.zeros(1, 2, 16, 16)
    torch.testing.assert_close(loaded(x, x, t, e), model.eval()(x, x, t, e), atol=0, rtol=0)


def _corrupt(folder, how):
    cfg, weights = folder / "config.json", folder / "unet" / "diffusion_pytorch_model.safetensors"
    if how == "missing_config":
        cfg.unlink()
    elif how == "bad_json":
        cfg.write_text("{not json")
    elif how == "wrong_type":
        cfg.write_text(json.dumps({**json.loads(cfg.read_text()), "type": "someone.else"}))
    elif how == "wrong_version":
        cfg.write_text(json.dumps({**json.loads(cfg.read_text()), "format_version": 99}))
    elif how == "bad_model_config":
        meta = json.loads(cfg.read_text())
        meta["model"]["norm_num_groups"] = 3
        cfg.write_text(json.dumps(meta))
    elif how == "other_shape":
        meta = json.loads(cfg.read_text())
        meta["model"]["block_out_channels"] = [8, 32]
        cfg.write_text(json.dumps(meta))
    elif how == "missing_weights":
        weights.unlink()
    elif how == "truncated_weights":
        weights.write_bytes(weights.read_bytes()[:1000])
    elif how == "pickle_weights":
        weights.write_bytes(b"\x80\x04\x95" + b"\x00" * 64)


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("missing_config", "missing config.json"),
        ("bad_json", "not valid JSON"),
        ("wrong_type", "someone.else"),
        ("wrong_version", "format_version 99"),
        ("bad_model_config", "norm_num_groups"),
        ("other_shape", "shape"),
        ("missing_weights", "missing unet/diffusion_pytorch_model.safetensors"),
        ("truncated_weights", "cannot read weights"),
        ("pickle_weights", "cannot read weights"),
    ],
)
def test_from_pretrained_errors(tmp_path, how, message):
    TopViewDiffusionModel.from_config(TINY).save_pretrained(tmp_path)
    _corrupt(tmp_path, how)
    with pytest.raises(CheckpointError, match=message):
        TopViewDiffusionModel.from_pretrained(tmp_path)


def test_from_pretrained_missing_folder(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        DiffusionPlanner.from_pretrained(tmp_path / "nope")


# --- planner --------------------------------------------------------------------------------------


class RidgeModel(torch.nn.Module):
    """Predicts a trajectory along one row of the model grid (u from 8 to 56)."""

    def __init__(self, config, row):
        super().__init__()
        self.config = config
        self.row = row
        self.anchor = torch.nn.Parameter(torch.zeros(1))

    def forward(self, noisy, image, timesteps, endpoints=None):
        x0 = torch.full_like(noisy, -1.0)
        x0[:, 2, self.row, 8:57] = 1.0
        return x0


def test_planner_follows_model_and_scales_back_to_input_pixels():
    planner = DiffusionPlanner(RidgeModel(TINY64, row=32), SamplerConfig(num_steps=3, num_candidates=2))
    assert isinstance(planner, Planner)
    image = np.zeros((128, 256, 3), np.uint8)  # W=256, H=128: scale 4 in u, 2 in v
    start, goal = (32 * 4 + 1.5, 32 * 2 + 0.5), (56 * 4 + 1.5, 32 * 2 + 0.5)  # on the ridge after scaling
    plan = planner.plan(image, start, goal)
    assert isinstance(plan, Plan) and plan.planner == "diffusion"
    assert tuple(plan.path_px[0]) == start and tuple(plan.path_px[-1]) == goal
    np.testing.assert_allclose(plan.path_px[:, 1], 64.5, atol=1e-6)  # row 32 of 64 -> v = 64.5 of 128
    assert np.all(np.diff(plan.path_px[:, 0]) > 0)
    assert plan.probability.shape == (128, 256) and plan.probability.dtype == np.float32
    # bilinear, pixel-centre aligned: the ridge row 32 covers input rows 64 and 65 symmetrically
    assert plan.probability[64, 160] == pytest.approx(0.75, abs=1e-3)
    assert plan.probability[65, 160] == pytest.approx(0.75, abs=1e-3)
    assert plan.probability[10, 160] < 0.01
    assert plan.confidence > 0.99 and plan.path_m is None
    assert plan.info["num_steps"] == 3 and plan.info["num_candidates"] == 2
    assert plan.info["scheduler"] == "DDIMScheduler"
    json.dumps(plan.info)


def test_planner_pixels_to_metres_and_batch(tmp_path):
    to_m = lambda uv: np.stack([uv[:, 0] * 0.01, -uv[:, 1] * 0.01], axis=1)  # noqa: E731
    planner = DiffusionPlanner(
        RidgeModel(TINY64, row=20), SamplerConfig(num_steps=2, num_candidates=1), pixels_to_metres=to_m
    )
    img = np.zeros((64, 64, 3), np.uint8)
    plans = planner.plan_batch([img, img], [(8, 20), (10, 20)], [(50, 20), (40, 20)])
    assert len(plans) == 2 and tuple(plans[1].path_px[-1]) == (40.0, 20.0)
    np.testing.assert_allclose(plans[0].path_m, to_m(plans[0].path_px))


def test_planner_with_a_real_checkpoint_is_reproducible(tmp_path):
    TopViewDiffusionModel.from_config(TINY, seed=0).save_pretrained(
        tmp_path, sampler=SamplerConfig(num_steps=2)
    )
    planner = DiffusionPlanner.from_pretrained(tmp_path)
    assert planner.sampler.num_steps == 2
    planner3 = DiffusionPlanner.from_pretrained(
        tmp_path, sampler=SamplerConfig(num_steps=3, num_candidates=2)
    )
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (40, 30, 3), dtype=np.uint8)
    a = planner3.plan(image, (2.0, 3.0), (25.0, 35.0))
    b = planner3.plan_batch([image], [(2.0, 3.0)], [(25.0, 35.0)])[0]
    np.testing.assert_array_equal(a.path_px, b.path_px)
    np.testing.assert_array_equal(a.probability, b.probability)
    assert a.probability.shape == (40, 30) and 0.0 <= a.confidence <= 1.0
    assert a.info["num_steps"] == 3 and len(a.info["candidate_scores"]) == 2


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((16, 16), np.uint8),
        np.zeros((16, 16, 1), np.uint8),
        np.zeros((16, 16, 4), np.uint8),
        np.full((16, 16, 3), 65535, np.uint16),
        np.full((16, 16, 3), 1.0, np.float32),
    ],
)
def test_image_conversions(image):
    rgb = to_rgb_uint8(image)
    assert rgb.shape == (16, 16, 3) and rgb.dtype == np.uint8
    assert rgb.max() in (0, 255)


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((16, 16, 2), np.uint8),
        np.zeros((16,), np.uint8),
        np.zeros((16, 16, 3), bool),
        np.full((16, 16, 3), 2.0),
        np.full((16, 16, 3), np.nan),
        np.zeros((0, 16, 3), np.uint8),
    ],
)
def test_bad_images_raise(image):
    with pytest.raises(InputError):
        to_rgb_uint8(image)


@pytest.mark.parametrize("start", [(-1.0, 5.0), (5.0, 16.0), (float("nan"), 3.0), (1.0, 2.0, 3.0)])
def test_start_outside_image_raises(start):
    planner = DiffusionPlanner(RidgeModel(TINY, row=5), SamplerConfig(num_steps=1, num_candidates=1))
    with pytest.raises(InputError):
        planner.plan(np.zeros((16, 16, 3), np.uint8), start, (8.0, 8.0))
