"""Data folders and training runs never mix two generations, damaged data is a one-line error naming the file,
and generation workers die with their parent.

Every case is small: 4-sample splits in 2-sample shards, one worker unless the case is about workers.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from torch.utils.data import Dataset

from impedance_diffusion.cli.main import main
from impedance_diffusion.data.generate import GenerateConfig, generate_split
from impedance_diffusion.data.sample import TopviewSampleConfig
from impedance_diffusion.data.shards import ShardReader
from impedance_diffusion.data.torch_dataset import TopviewTorchDataset
from impedance_diffusion.data.verify import verify_data_folder
from impedance_diffusion.data.workers import set_parent_death_signal
from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig
from impedance_diffusion.planning.diffusion.masks import make_target
from impedance_diffusion.training.config import TrainRunConfig
from impedance_diffusion.training.loop import TrainingDivergedError, train

TINY = DiffusionModelConfig(sample_size=16, block_out_channels=(8, 16), norm_num_groups=4)
ON_LINUX = sys.platform.startswith("linux") and Path("/proc/self/stat").is_file()


def _config(split: str = "val", seed: int = 5, **kw) -> GenerateConfig:
    return GenerateConfig(
        split, kw.pop("num_samples", 4), seed=seed, shard_size=kw.pop("shard_size", 2), **kw
    )


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """A data folder with train and val splits of 4 samples (seed 5), generated once per module."""
    root = tmp_path_factory.mktemp("pristine")
    for split in ("train", "val"):
        generate_split(root, _config(split), progress=False)
    return root


@pytest.fixture
def data(pristine, tmp_path) -> Path:
    """A private copy of :func:`pristine` that a case may damage."""
    shutil.copytree(pristine, tmp_path / "data")
    return tmp_path / "data"


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("impdiff: error:")]
    assert len(errors) == 1 and "Traceback" not in "\n".join(err), err
    return errors[0]


# --- resuming a generation: same identity or a refusal ----------------------------------------------------


@pytest.mark.parametrize(
    ("change", "field", "was", "now"),
    [
        ({"seed": 6}, "seed", "5", "6"),
        ({"num_samples": 6}, "num_samples", "4", "6"),
        ({"shard_size": 4}, "shard_size", "2", "4"),
        (
            {"sample": TopviewSampleConfig(floorplan_fraction=0.5)},
            "sample_config.floorplan_fraction",
            "0.4",
            "0.5",
        ),
    ],
)
def test_resume_with_another_identity_is_refused(data, change, field, was, now):
    before = _digests(data / "val")
    with pytest.raises(ConfigError) as info:
        generate_split(data, GenerateConfig(**{**_config().__dict__, **change}), progress=False)
    message = str(info.value)
    assert f"field '{field}' was {was}, now {now}" in message and "\n" not in message
    assert _digests(data / "val") == before  # nothing touched, the manifest still says seed 5


def test_resume_of_a_killed_run_with_another_seed_is_refused(data):
    (
        data / "val" / "manifest.json"
    ).unlink()  # killed before the manifest: only generation.json says what it is
    shutil.rmtree(data / "val" / "shard_00001")
    with pytest.raises(ConfigError, match="field 'seed' was 5, now 6"):
        generate_split(data, _config(seed=6), progress=False)
    assert not (data / "val" / "shard_00001").exists()


def test_generator_version_is_part_of_the_identity(data):
    path = data / "val" / "manifest.json"
    manifest = json.loads(path.read_text())
    path.write_text(json.dumps({**manifest, "generator_version": 0}))
    with pytest.raises(ConfigError, match="field 'generator_version' was 0, now 1"):
        generate_split(data, _config(), progress=False)


def test_shards_of_unknown_origin_are_refused(data):
    for name in ("manifest.json", "generation.json"):
        (data / "val" / name).unlink()
    with pytest.raises(InputError, match="seed and settings are unknown"):
        generate_split(data, _config(), progress=False)


def test_cli_seed_mismatch_is_one_line_and_touches_no_split(data, capsys):
    before = _digests(data)
    code = main(["data", "generate", "--out", str(data), "--n", "4", "--shard-size", "2", "--seed", "6"])
    assert code == 2
    assert "field 'seed' was 5, now 6" in _one_line_error(capsys)
    assert _digests(data) == before


def test_other_worker_count_resumes(data):
    before = _digests(data / "val")
    generate_split(data, _config(workers=2), progress=False)
    assert _digests(data / "val") == before


# --- --overwrite ------------------------------------------------------------------------------------------


def test_overwrite_equals_a_fresh_run_byte_for_byte(data, tmp_path):
    generate_split(data, _config(seed=6), progress=False, overwrite=True)
    generate_split(tmp_path / "fresh", _config(seed=6), progress=False)
    assert _digests(data / "val") == _digests(tmp_path / "fresh" / "val")
    assert not list(data.glob(".val.wipe-*"))


def test_cli_overwrite_restarts_every_split(data, tmp_path, capsys):
    args = ["data", "generate", "--n", "4", "--shard-size", "2", "--seed", "6", "--workers", "1", "--split"]
    assert main([*args, "train", "--out", str(data), "--overwrite"]) == 0
    assert main([*args, "train", "--out", str(tmp_path / "fresh")]) == 0
    assert _digests(data / "train") == _digests(tmp_path / "fresh" / "train")
    assert json.loads((data / "val" / "manifest.json").read_text())["seed"] == 5  # other splits untouched


def test_overwrite_never_deletes_a_folder_it_did_not_write(tmp_path):
    foreign = tmp_path / "out" / "val"
    foreign.mkdir(parents=True)
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="not a generated split"):
        generate_split(tmp_path / "out", _config(), progress=False, overwrite=True)
    assert (foreign / "thesis.tex").read_text() == "precious"


# --- damaged shards are regenerated on resume -------------------------------------------------------------


@pytest.mark.parametrize(
    "damage",
    [
        lambda shard: shard.joinpath("images.npy").write_bytes(
            shard.joinpath("images.npy").read_bytes()[:300]
        ),
        lambda shard: shard.joinpath("shard.json").unlink(),
        lambda shard: shard.joinpath("scenes.json").write_text("[]\n"),
    ],
    ids=["truncated-images", "no-shard-record", "edited-scenes"],
)
def test_damaged_shard_is_regenerated_on_resume(data, pristine, damage, caplog):
    damage(data / "val" / "shard_00001")
    with caplog.at_level(logging.WARNING, logger="impedance_diffusion.data.generate"):
        generate_split(data, _config(), progress=False)
    assert _digests(data / "val") == _digests(pristine / "val")
    assert any("shard_00001" in r.getMessage() and "regenerating" in r.getMessage() for r in caplog.records)


def test_truncated_images_are_logged_and_regenerated(data, pristine, caplog):
    images = data / "val" / "shard_00000" / "images.npy"
    images.write_bytes(images.read_bytes()[:-100])
    with caplog.at_level(logging.WARNING, logger="impedance_diffusion.data.generate"):
        generate_split(data, _config(), progress=False)
    assert images.read_bytes() == (pristine / "val" / "shard_00000" / "images.npy").read_bytes()
    assert any("images.npy checksum mismatch; regenerating" in r.getMessage() for r in caplog.records)


# --- impdiff data verify ----------------------------------------------------------------------------------


def test_verify_ok(data, capsys):
    assert main(["data", "verify", str(data)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out == [f"{data}: OK (train 4, val 4; 8 samples in 4 shards, checksums match)"]


def test_verify_lists_bad_shards(data, capsys):
    images = data / "val" / "shard_00001" / "images.npy"
    images.write_bytes(images.read_bytes()[:-1])
    shutil.rmtree(data / "train" / "shard_00000")
    assert main(["data", "verify", str(data)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert f"{data / 'val' / 'shard_00001'}: images.npy checksum mismatch" in out
    assert f"{data / 'train' / 'shard_00000'}: missing" in out
    assert out[-1].startswith(f"{data}: 2 problems")


def test_verify_catches_an_edited_manifest(data):
    path = data / "val" / "manifest.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "seed": 6}))  # claims another seed
    report = verify_data_folder(data)
    assert not report.ok and any("generation_id does not match" in p for p in report.problems)


def test_verify_one_split_folder_as_json(data, capsys):
    assert main(["data", "verify", str(data / "val"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] and [s["samples"] for s in result["splits"]] == [4]


@pytest.mark.parametrize("where", ["empty", "missing", "file"])
def test_verify_not_a_data_folder_exits_2(tmp_path, capsys, where):
    target = tmp_path / where
    if where == "empty":
        target.mkdir()
    elif where == "file":
        target.write_text("x")
    assert main(["data", "verify", str(target)]) == 2
    assert "not a data folder" in _one_line_error(capsys)


# --- reading damaged data: one line naming the file -------------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda m: "{not json", "invalid JSON"),
        (lambda m: "[1, 2]", "expected a JSON object"),
        (lambda m: {k: v for k, v in m.items() if k != "num_shards"}, "field 'num_shards' missing"),
        (lambda m: {**m, "num_shards": "2"}, "field 'num_shards' = '2': expected int"),
        (lambda m: {**m, "num_samples": True}, "field 'num_samples' = True: expected int"),
        (lambda m: {**m, "resolution_px": 2}, "field 'resolution_px' = 2: must be >= 8"),
        (lambda m: {**m, "num_shards": 5}, "make 2"),
        (lambda m: {**m, "num_samples": 3}, "lists 3 samples, the shards hold 4"),
    ],
    ids=["bad-json", "not-object", "missing-key", "str-count", "bool-count", "tiny-res", "shards", "samples"],
)
def test_damaged_manifest_is_one_line_naming_it(data, edit, expected):
    path = data / "val" / "manifest.json"
    new = edit(json.loads(path.read_text()))
    path.write_text(new if isinstance(new, str) else json.dumps(new))
    with pytest.raises(InputError) as info:
        ShardReader(data / "val")
    message = str(info.value)
    assert expected in message and "\n" not in message
    assert message.startswith(str(path)) or str(data / "val") in message


@pytest.mark.parametrize(
    ("name", "damage", "expected"),
    [
        ("images.npy", lambda b: b[:-64], "not a readable .npy array"),
        ("images.npy", lambda b: b[:40], "not a readable .npy array"),
        ("targets.npy", lambda b: b"", "not a readable .npy array"),
        ("occupancy.npy", lambda b: b"PK\x03\x04 not an array at all", "not a readable .npy array"),
    ],
    ids=["truncated-body", "truncated-header", "empty", "not-npy"],
)
def test_damaged_array_is_one_line_naming_it(data, name, damage, expected):
    path = data / "val" / "shard_00001" / name
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(InputError) as info:
        ShardReader(data / "val")
    assert str(info.value).startswith(f"{path}: {expected}") and "\n" not in str(info.value)


class _Marker:
    """Unpickling this creates a file: proof that a loader ran pickle."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def test_pickled_array_is_refused_not_unpickled(data, tmp_path):
    marker = tmp_path / "unpickled"
    path = data / "val" / "shard_00000" / "start_px.npy"
    np.save(path, np.array([_Marker(str(marker))] * 2, dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match="start_px.npy: not a readable .npy array"):
        ShardReader(data / "val")
    with pytest.raises(InputError, match="start_px.npy"):
        TopviewTorchDataset(data, "val")
    assert not marker.exists()
    assert not verify_data_folder(data).ok and not marker.exists()


def test_arrays_of_mismatched_length_are_refused(data):
    path = data / "val" / "shard_00001" / "goal_px.npy"
    np.save(path, np.load(path)[:1], allow_pickle=False)
    with pytest.raises(InputError, match=r"goal_px.npy: shape \(1, 2\), expected \(2, 2\)"):
        ShardReader(data / "val")


def test_damaged_scene_list_is_one_line(data):
    (data / "val" / "shard_00001" / "scenes.json").write_text("{")
    reader = ShardReader(data / "val")
    with pytest.raises(InputError, match="scenes.json: unreadable scene list"):
        reader.scene(3)


def test_evaluation_on_damaged_data_is_an_input_error(data):
    from impedance_diffusion.evaluation.planner_cases import cases_from_split

    (data / "val" / "manifest.json").write_text('{"kind": "topview"}')
    with pytest.raises(InputError, match="manifest.json: corrupt manifest"):
        cases_from_split(data, "val")


# --- training: resume checks, --overwrite, non-finite values ----------------------------------------------

_TRAIN = ["train", "--channels", "8,16", "--batch-size", "2", "--epochs", "1", "--max-steps", "2"]
_TRAIN += ["--val-limit", "2", "--no-progress", "--checkpoint-every", "1", "--lr", "1e-3", "-q"]


@pytest.fixture
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_cli_train_resume_refuses_other_data_and_seed_overwrite_restarts(
    data, tmp_path, capsys, one_torch_thread
):
    other = tmp_path / "other"
    for split in ("train", "val"):
        generate_split(other, _config(split, seed=9), progress=False)
    out = tmp_path / "run"
    assert main([*_TRAIN, "--data", str(data), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main([*_TRAIN, "--data", str(other), "--out", str(out)]) == 2
    line = _one_line_error(capsys)
    assert "cannot resume: the data differ" in line and "train.manifest_sha256" in line
    assert main([*_TRAIN, "--data", str(data), "--out", str(out), "--seed", "3"]) == 2
    assert "run setting 'seed' was 0, now 3" in _one_line_error(capsys)
    assert main([*_TRAIN, "--data", str(data), "--out", str(out), "--limit", "2"]) == 2
    assert "'train.samples' was 4, now 2" in _one_line_error(capsys)
    assert main([*_TRAIN, "--data", str(other), "--out", str(out), "--overwrite", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    state = json.loads((out / "last" / "training_state.json").read_text())
    assert (
        result["global_step"] == 2
        and state["data"]["train"]["manifest_sha256"]
        == hashlib.sha256((other / "train" / "manifest.json").read_bytes()).hexdigest()
    )


def test_resume_names_the_model_field(tmp_path, one_torch_thread):
    from tests.unit.test_training import LineDataset

    run = TrainRunConfig(epochs=1, batch_size=4, warmup_steps=0, progress=False)
    train(run, TINY, LineDataset(8), None, tmp_path)
    other = DiffusionModelConfig(**{**TINY.to_dict(), "endpoint_condition": False})
    with pytest.raises(ConfigError, match="field 'endpoint_condition' was True, now False"):
        train(run, other, LineDataset(8), None, tmp_path)


@pytest.mark.parametrize("lr", ["inf", "nan", "-inf"])
def test_cli_non_finite_learning_rate_is_refused(data, tmp_path, capsys, lr):
    out = tmp_path / "run"
    assert main([*_TRAIN, f"--lr={lr}", "--data", str(data), "--out", str(out)]) == 2
    assert "learning_rate" in _one_line_error(capsys)
    assert not (out / "last").exists() and not (out / "final").exists()


def _all_saved_tensors_finite(out: Path) -> bool:
    files = list(out.rglob("*.safetensors"))
    return all(torch.isfinite(t).all() for f in files for t in load_file(str(f)).values())


def test_cli_run_diverging_on_nan_targets_exits_1_and_saves_nothing_non_finite(
    data, tmp_path, capsys, one_torch_thread
):
    for shard in ("shard_00000", "shard_00001"):  # readable arrays, but a non-finite label in every batch
        path = data / "train" / shard / "targets.npy"
        targets = np.load(path, allow_pickle=False)
        targets[:, 2, 0, 0] = np.nan
        np.save(path, targets, allow_pickle=False)
    out = tmp_path / "run"
    assert main([*_TRAIN, "--data", str(data), "--out", str(out)]) == 1
    line = _one_line_error(capsys)
    assert "step 1: the loss (nan) is not finite" in line and "nothing non-finite was saved" in line
    assert not (out / "last").exists() and not (out / "final").exists()


class _NanTargets(Dataset):
    def __init__(self, n: int = 8, size: int = 16) -> None:
        self.n, self.size = n, size

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        target = make_target(
            (self.size, self.size), (2.0, 2.0), (12.0, 12.0), np.array([[2.0, 2.0], [12.0, 12.0]])
        )
        target[2, 5, 5] = np.nan
        return {"image": torch.zeros(3, self.size, self.size), "target": torch.from_numpy(target)}


def test_non_finite_loss_stops_before_any_checkpoint(tmp_path, one_torch_thread):
    run = TrainRunConfig(epochs=1, batch_size=4, warmup_steps=0, checkpoint_every_steps=1, progress=False)
    with pytest.raises(
        TrainingDivergedError, match="step 1: the loss \\(nan\\) is not finite.*no checkpoint"
    ):
        train(run, TINY, _NanTargets(), None, tmp_path)
    assert not (tmp_path / "last").exists() and not (tmp_path / "final").exists()


def test_non_finite_weights_are_never_checkpointed(tmp_path, one_torch_thread):
    from tests.unit.test_training import LineDataset

    # decoupled weight decay of lr * 1e40 sends every weight to +-inf in one step while the loss was finite
    run = TrainRunConfig(
        epochs=1,
        batch_size=4,
        warmup_steps=0,
        max_steps=1,
        weight_decay=1e40,
        learning_rate=1.0,
        progress=False,
    )
    with pytest.raises(TrainingDivergedError, match="the weights are not finite"):
        train(run, TINY, LineDataset(8), None, tmp_path)
    assert not (tmp_path / "final").exists() and _all_saved_tensors_finite(tmp_path)


# --- workers die with their parent ------------------------------------------------------------------------


def _children(pid: int) -> dict[int, str]:
    """``{child pid: command line}`` of the live (non-zombie) children of ``pid``, read from /proc."""
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                found[int(entry.name)] = cmdline
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # an orphan's zombie waits for init to reap it: it is not running


def _wait_gone(pids, timeout_s: float) -> set[int]:
    deadline = time.monotonic() + timeout_s
    left = set(pids)
    while left and time.monotonic() < deadline:
        left = {p for p in left if _alive(p)}
        time.sleep(0.05)
    return left


def _kill_leftovers(pids, marker: str) -> None:
    """SIGKILL those of ``pids`` still running this test's command (``marker`` in their command line)."""
    for p in pids:
        with contextlib.suppress(OSError):
            if _alive(p) and marker in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace"):
                os.kill(p, signal.SIGKILL)


@pytest.mark.skipif(not ON_LINUX, reason="reads /proc")
def test_sigkill_of_impdiff_data_generate_takes_its_workers_down(tmp_path):
    out = tmp_path / "data"
    cmd = [
        sys.executable,
        "-m",
        "impedance_diffusion",
        "data",
        "generate",
        "--out",
        str(out),
        "--split",
        "train",
    ]
    cmd += ["--n", "400", "--shard-size", "2", "--workers", "2", "-q"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    workers: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            workers = {p: c for p, c in _children(proc.pid).items() if "spawn_main" in c}
            if len(workers) == 2 and list((out / "train").glob("shard_*[0-9]")):
                break
            time.sleep(0.05)
        assert len(workers) == 2, f"expected 2 workers, saw {workers}"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        left = _wait_gone(workers, timeout_s=5.0)
        assert not left, f"workers {sorted(left)} outlived their SIGKILLed parent"
        assert not (out / "train" / "manifest.json").exists()
    finally:
        proc.kill()
        _kill_leftovers(workers, "spawn_main")


@pytest.mark.skipif(not ON_LINUX, reason="reads /proc")
def test_watchdog_alone_ends_an_orphan(tmp_path):
    """Without the death signal (other systems), the watchdog thread still ends a worker whose parent died."""
    child = (
        "import os; from impedance_diffusion.data.workers import _watch_parent; "
        "_watch_parent(os.getppid(), 0.05)"
    )
    parent = (
        "import subprocess, sys, time; "
        f"p = subprocess.Popen([sys.executable, '-c', {child!r}]); print(p.pid, flush=True); time.sleep(60)"
    )
    proc = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    grandchild = int(proc.stdout.readline())
    try:
        time.sleep(0.3)
        assert _alive(grandchild)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        assert not _wait_gone([grandchild], timeout_s=5.0)
    finally:
        proc.kill()
        proc.stdout.close()
        _kill_leftovers([grandchild], "_watch_parent")


@pytest.mark.skipif(not ON_LINUX, reason="prctl is Linux only")
def test_parent_death_signal_is_armed_on_linux():
    assert set_parent_death_signal(0)  # signal 0 disarms it again for this test process
