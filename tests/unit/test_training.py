"""The training loop: schedule, shuffling, loss, checkpoints, and exact resumption (tiny runs only)."""

import csv
import json
import math

import numpy as np
import pytest
import torch
from torch.utils.data import Dataset

from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig, SamplerConfig
from impedance_diffusion.planning.diffusion.masks import make_target
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.training.config import TrainRunConfig
from impedance_diffusion.training.loop import (
    diffusion_loss,
    dihedral,
    epoch_batches,
    learning_rate_at,
    train,
)

from ..conftest import TINY_MODEL_CONFIG as TINY

pytestmark = pytest.mark.usefixtures("one_thread")


class LineDataset(Dataset):
    """Random images with straight start-goal lines drawn by the shared mask functions."""

    def __init__(self, n, size=16, seed=0):
        rng = np.random.default_rng(seed)
        self.items = []
        for _ in range(n):
            a, b = rng.uniform(1, size - 2, 2), rng.uniform(1, size - 2, 2)
            self.items.append(
                {
                    "image": torch.from_numpy(rng.uniform(-1, 1, (3, size, size)).astype(np.float32)),
                    "target": torch.from_numpy(make_target((size, size), a, b, np.stack([a, b]))),
                    "start_px": torch.tensor(a, dtype=torch.float32),
                    "goal_px": torch.tensor(b, dtype=torch.float32),
                }
            )

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


class KilledError(Exception):
    pass


class InterruptingDataset(Dataset):
    """Raises on the n-th item access, like a process killed mid-epoch."""

    def __init__(self, base, fail_on_call):
        self.base, self.fail_on_call, self.calls = base, fail_on_call, 0

    def __len__(self):
        return len(self.base)

    def __getitem__(self, i):
        self.calls += 1
        if self.calls == self.fail_on_call:
            raise KilledError
        return self.base[i]


def _run(**kw):
    base = {
        "epochs": 3,
        "batch_size": 4,
        "warmup_steps": 2,
        "checkpoint_every_steps": 3,
        "log_every_steps": 1,
        "progress": False,
        "learning_rate": 2e-3,
    }
    return TrainRunConfig(**{**base, **kw})


def _params(folder):
    model = TopViewDiffusionModel.from_pretrained(folder)
    return {k: v.clone() for k, v in model.state_dict().items()}


def test_learning_rate_schedule():
    run = TrainRunConfig(learning_rate=1.0, warmup_steps=4, lr_schedule="cosine")
    assert [learning_rate_at(s, run, 20) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert learning_rate_at(4, run, 20) == pytest.approx(1.0)
    assert learning_rate_at(12, run, 20) == pytest.approx(0.5)
    assert learning_rate_at(20, run, 20) == pytest.approx(0.0, abs=1e-12)
    const = TrainRunConfig(learning_rate=0.1, warmup_steps=0, lr_schedule="constant")
    assert learning_rate_at(1000, const, 20) == 0.1


def test_epoch_batches_seeded_disjoint_and_equal_length():
    e0 = epoch_batches(23, 4, 1, 0, seed=1, epoch=0)
    assert e0 == epoch_batches(23, 4, 1, 0, seed=1, epoch=0)
    assert e0 != epoch_batches(23, 4, 1, 0, seed=1, epoch=1)
    assert len(e0) == 5 and all(len(b) == 4 for b in e0) and len({i for b in e0 for i in b}) == 20
    r0, r1 = (epoch_batches(23, 4, 2, r, seed=1, epoch=0) for r in (0, 1))
    assert len(r0) == len(r1) == 2
    assert not {i for b in r0 for i in b} & {i for b in r1 for i in b}
    assert [b for pair in zip(r0, r1, strict=True) for b in pair] == e0[:4]  # same order as one process


def test_dihedral_group():
    x = torch.arange(9.0).reshape(1, 3, 3)
    images = {tuple(dihedral(x, k).flatten().tolist()) for k in range(8)}
    assert len(images) == 8
    assert torch.equal(dihedral(x, 0), x) and torch.equal(dihedral(x, 4), torch.flip(x, dims=(-1,)))


def test_loss_weights():
    target = torch.zeros(2, 3, 4, 4)
    pred = torch.zeros(2, 3, 4, 4)
    pred[:, 0], pred[:, 1], pred[:, 2] = 1.0, 2.0, 3.0  # MSE start 1, goal 4, trajectory 9
    run = TrainRunConfig()
    loss, parts = diffusion_loss(pred, target, run)
    assert parts == {"traj": 9.0, "start": 1.0, "goal": 4.0}
    assert float(loss) == pytest.approx(1 * 2 * 9 + 2 * 0.5 * (1 * 1 + 2 * 4))
    custom = TrainRunConfig(w_traj=1.0, lambda_end=0.0)
    assert float(diffusion_loss(pred, target, custom)[0]) == pytest.approx(9.0)


def test_run_config_rejects():
    with pytest.raises(ConfigError, match="batch_size"):
        TrainRunConfig(batch_size=0)
    with pytest.raises(ConfigError, match="lr_schedule"):
        TrainRunConfig(lr_schedule="step")
    with pytest.raises(ConfigError, match="adam_betas"):
        TrainRunConfig(adam_betas=(0.9, 1.0))
    with pytest.raises(ConfigError, match="w_goal"):
        TrainRunConfig(w_goal=-1.0)


def test_train_writes_logs_and_checkpoints(tmp_path):
    result = train(
        _run(),
        TINY,
        LineDataset(16),
        LineDataset(6, seed=1),
        tmp_path,
        sampler_defaults=SamplerConfig(num_steps=3),
    )
    assert result.global_step == 12 and result.epochs_completed == 3 and result.samples_per_s > 0
    with (tmp_path / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(1, 13))
    assert [int(r["epoch"]) for r in rows] == [0] * 4 + [1] * 4 + [2] * 4
    assert float(rows[1]["lr"]) == pytest.approx(2e-3)
    losses = [float(r["loss"]) for r in rows]
    assert np.mean(losses[-3:]) < 0.9 * np.mean(losses[:3])  # it learns
    with (tmp_path / "val.csv").open() as f:
        val = list(csv.DictReader(f))
    assert [int(r["step"]) for r in val] == [4, 8, 12]
    assert float(val[-1]["val_loss"]) == pytest.approx(result.val_loss)
    state = json.loads((tmp_path / "last" / "training_state.json").read_text())
    assert (state["global_step"], state["epoch"], state["batch_in_epoch"]) == (12, 3, 0)
    suffixes = {p.suffix for p in tmp_path.rglob("*") if p.is_file()}
    assert suffixes <= {".json", ".safetensors", ".csv"}  # nothing pickled
    again = train(_run(), TINY, LineDataset(16), LineDataset(6, seed=1), tmp_path)  # finished: nothing to do
    assert again.global_step == 12 and again.val_loss == pytest.approx(result.val_loss, abs=1e-12)
    assert len(list(csv.DictReader((tmp_path / "metrics.csv").open()))) == 12
    planner = DiffusionPlanner.from_pretrained(result.final_dir)
    assert planner.sampler.num_steps == 3
    plan = planner.plan(np.zeros((16, 16, 3), np.uint8), (2.0, 2.0), (13.0, 12.0))
    assert tuple(plan.path_px[0]) == (2.0, 2.0) and tuple(plan.path_px[-1]) == (13.0, 12.0)


@pytest.mark.parametrize("ema_decay", [None, 0.9])
def test_interrupted_run_resumes_to_identical_weights(tmp_path, ema_decay):
    train_ds, val_ds = LineDataset(16), LineDataset(6, seed=1)
    unbroken = train(_run(ema_decay=ema_decay), TINY, train_ds, val_ds, tmp_path / "a")

    # 1 access for the format check, 16 for epoch 0, 12 for steps 5-7: killed fetching step 8
    with pytest.raises(KilledError):
        train(_run(ema_decay=ema_decay), TINY, InterruptingDataset(train_ds, 30), val_ds, tmp_path / "b")
    state = json.loads((tmp_path / "b" / "last" / "training_state.json").read_text())
    assert (state["global_step"], state["epoch"], state["batch_in_epoch"]) == (6, 1, 2)
    assert not (tmp_path / "b" / "final").exists()
    assert (tmp_path / "b" / "last" / "ema.safetensors").is_file() == (ema_decay is not None)
    if ema_decay is not None:
        assert state["ema_updates"] == 6
    resumed = train(
        _run(num_workers=0, progress=False, ema_decay=ema_decay), TINY, train_ds, val_ds, tmp_path / "b"
    )
    extra = json.loads((tmp_path / "b" / "final" / "config.json").read_text())["extra"]
    assert extra["ema_decay"] == ema_decay
    if ema_decay is not None:  # the final checkpoint holds the average, not the last raw weights
        raw = TopViewDiffusionModel.from_pretrained(tmp_path / "b" / "last" / "model").state_dict()
        final = _params(resumed.final_dir)
        assert any(not torch.allclose(raw[k], final[k]) for k in raw)

    assert resumed.global_step == unbroken.global_step == 12
    pa, pb = _params(unbroken.final_dir), _params(resumed.final_dir)
    assert pa.keys() == pb.keys()
    for key in pa:
        torch.testing.assert_close(pb[key], pa[key], atol=1e-6, rtol=0, msg=key)
    assert resumed.val_loss == pytest.approx(unbroken.val_loss, abs=1e-6)
    # rows logged after the checkpoint were replaced, not duplicated
    for name, column in (("metrics.csv", "loss"), ("val.csv", "val_loss")):
        a_rows = list(csv.DictReader((tmp_path / "a" / name).open()))
        b_rows = list(csv.DictReader((tmp_path / "b" / name).open()))
        assert [r["step"] for r in a_rows] == [r["step"] for r in b_rows]
        for ra, rb in zip(a_rows, b_rows, strict=True):
            assert float(rb[column]) == pytest.approx(float(ra[column]), abs=1e-6)


def test_resume_with_other_settings_is_refused(tmp_path):
    train(_run(epochs=1), TINY, LineDataset(8), None, tmp_path)
    with pytest.raises(ConfigError, match="learning_rate"):
        train(_run(epochs=1, learning_rate=1e-2), TINY, LineDataset(8), None, tmp_path)
    other = DiffusionModelConfig(**{**TINY.to_dict(), "endpoint_condition": False})
    with pytest.raises(ConfigError, match="model configuration"):
        train(_run(epochs=1), other, LineDataset(8), None, tmp_path)


def test_swap_interrupted_checkpoint_is_recovered(tmp_path):
    train(_run(epochs=1, max_steps=1), TINY, LineDataset(8), None, tmp_path)
    (tmp_path / "last").rename(tmp_path / ".last.old")  # killed between the two renames of a swap
    (tmp_path / ".last.tmp").mkdir()  # and a half-written temp folder
    result = train(_run(epochs=1, max_steps=1), TINY, LineDataset(8), None, tmp_path)
    assert result.global_step == 1 and (tmp_path / "last" / "training_state.json").is_file()
    assert not (tmp_path / ".last.tmp").exists() and not (tmp_path / ".last.old").exists()


def test_max_steps_caps_the_run_and_the_schedule(tmp_path):
    result = train(
        _run(epochs=5, max_steps=3, lr_schedule="cosine", warmup_steps=0),
        TINY,
        LineDataset(8),
        None,
        tmp_path,
    )
    assert result.global_step == 3 and result.val_loss is None
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert float(rows[-1]["lr"]) == pytest.approx(2e-3 * 0.5 * (1 + math.cos(math.pi * 2 / 3)))


def test_bad_datasets(tmp_path):
    with pytest.raises(InputError, match="smaller than one global batch"):
        train(_run(), TINY, LineDataset(3), None, tmp_path)
    with pytest.raises(InputError, match="image"):
        train(_run(), TINY, LineDataset(8, size=8), None, tmp_path)


def test_a_fine_tuning_run_starts_from_the_checkpoints_weights(tmp_path):
    base = train(_run(epochs=1), TINY, LineDataset(8), None, tmp_path / "base")
    start = _params(base.final_dir)
    # a run that takes no optimizer step ends where it started: the checkpoint's weights, not a random draw
    tuned = train(
        _run(epochs=1, learning_rate=1e-12, warmup_steps=0, init_from=str(base.final_dir), max_steps=1),
        TINY,
        LineDataset(8, seed=5),
        None,
        tmp_path / "tuned",
    )
    end = _params(tuned.final_dir)
    assert all(torch.allclose(start[k], end[k], atol=1e-6) for k in start)
    fresh = train(
        _run(epochs=1, learning_rate=1e-12, warmup_steps=0, max_steps=1),
        TINY,
        LineDataset(8, seed=5),
        None,
        tmp_path / "fresh",
    )
    assert not all(torch.allclose(start[k], v, atol=1e-6) for k, v in _params(fresh.final_dir).items())
    state = json.loads((tmp_path / "tuned" / "last" / "training_state.json").read_text())
    assert state["run"]["init_from"] == str(base.final_dir)


def test_fine_tuning_a_checkpoint_of_another_model_is_one_line(tmp_path):
    base = train(_run(epochs=1, max_steps=1), TINY, LineDataset(8), None, tmp_path / "base")
    other = DiffusionModelConfig(**{**TINY.to_dict(), "endpoint_condition": False})
    with pytest.raises(ConfigError, match=r"init_from .*: the checkpoint's model field 'endpoint_condition'"):
        train(_run(epochs=1, init_from=str(base.final_dir)), other, LineDataset(8), None, tmp_path / "x")
