"""Files the package writes follow the user's umask (0644/0755 under 022); the retrieval cache folder is 0700."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
import torch

from impedance_diffusion import atomic_io
from impedance_diffusion.atomic_io import (
    current_umask,
    make_private_dir,
    replace_dir_atomic,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
from impedance_diffusion.checkpoint_io import write_checkpoint
from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel
from impedance_diffusion.training.state_io import save_training_state

TINY = DiffusionModelConfig(sample_size=16, block_out_channels=(8, 16), norm_num_groups=4)


@pytest.fixture(params=[(0o022, 0o644, 0o755), (0o077, 0o600, 0o700)], ids=["umask022", "umask077"])
def modes(request):
    """Set the umask for one test (restored after); yields the expected (file, folder) modes."""
    mask, file_mode, dir_mode = request.param
    old = os.umask(mask)
    try:
        yield file_mode, dir_mode
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _assert_tree(root: Path, file_mode: int, dir_mode: int) -> None:
    """``root`` and everything below it have the expected modes."""
    entries = [root, *root.rglob("*")]
    assert len(entries) > 1
    for p in entries:
        want = dir_mode if p.is_dir() else file_mode
        assert _mode(p) == want, f"{p.relative_to(root.parent)}: {oct(_mode(p))}, expected {oct(want)}"


def test_umask_is_read_without_changing_it(monkeypatch):
    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027
        monkeypatch.setattr(atomic_io, "_PROC_STATUS", Path("/nonexistent/status"))  # the portable fallback
        assert current_umask() == 0o027
        assert os.umask(0o027) == 0o027  # still in force afterwards
    finally:
        os.umask(old)


def test_atomic_json_text_bytes_and_parent_folders(tmp_path, modes):
    file_mode, dir_mode = modes
    out = tmp_path / "out"
    write_json_atomic(out / "a" / "x.json", {"a": 1})
    write_text_atomic(out / "a" / "y.txt", "text")
    write_bytes_atomic(out / "b" / "c" / "z.bin", b"\x00\x01")
    _assert_tree(out, file_mode, dir_mode)
    assert not list(out.rglob("*.tmp"))


def test_overwriting_a_private_file_gives_the_umask_mode(tmp_path, modes):
    file_mode, _ = modes
    path = tmp_path / "x.json"
    path.write_text("{}")
    path.chmod(0o600)
    write_json_atomic(path, {"b": 2})
    assert _mode(path) == file_mode


def test_replaced_folder(tmp_path, modes):
    file_mode, dir_mode = modes
    target = tmp_path / "target"

    def write(folder: Path) -> None:
        folder.mkdir(mode=0o700)  # a writer that makes its folder private still yields a shared one
        write_text_atomic(folder / "sub" / "f.txt", "new")

    replace_dir_atomic(target, write)
    replace_dir_atomic(target, write)  # over an existing folder too
    _assert_tree(target, file_mode, dir_mode)


def test_checkpoints_planner_and_generic(tmp_path, modes):
    file_mode, dir_mode = modes
    model = TopViewDiffusionModel.from_config(TINY)
    model.save_pretrained(tmp_path / "planner")
    write_checkpoint(tmp_path / "generic", torch.nn.Linear(2, 3), "test.linear", 1, {})
    _assert_tree(tmp_path / "planner", file_mode, dir_mode)
    _assert_tree(tmp_path / "generic", file_mode, dir_mode)


def test_training_state(tmp_path, modes):
    file_mode, dir_mode = modes
    layer = torch.nn.Linear(2, 2)
    optimizer = torch.optim.AdamW(layer.parameters())
    layer(torch.ones(1, 2)).sum().backward()
    optimizer.step()
    (tmp_path / "last").mkdir()
    save_training_state(tmp_path / "last", optimizer, {"type": "t", "format_version": 1})
    assert sorted(p.name for p in (tmp_path / "last").iterdir()) == [
        "optimizer.safetensors",
        "training_state.json",
    ]
    _assert_tree(tmp_path / "last", file_mode, dir_mode)


def test_training_run_outputs(tmp_path, modes):
    from impedance_diffusion.training.config import TrainRunConfig
    from impedance_diffusion.training.loop import train

    from .test_training import LineDataset

    file_mode, dir_mode = modes
    run = TrainRunConfig(epochs=1, batch_size=4, warmup_steps=1, checkpoint_every_steps=1, progress=False)
    result = train(run, TINY, LineDataset(8), LineDataset(4, seed=1), tmp_path / "run")
    assert (result.final_dir / "unet" / "diffusion_pytorch_model.safetensors").is_file()
    assert (result.last_dir / "model" / "unet" / "config.json").is_file()
    _assert_tree(tmp_path / "run", file_mode, dir_mode)


def test_dataset_shards(tmp_path, modes):
    from impedance_diffusion.data.generate import GenerateConfig, generate_split

    file_mode, dir_mode = modes
    generate_split(tmp_path / "data", GenerateConfig("val", 2, seed=1, shard_size=1), progress=False)
    assert (tmp_path / "data" / "val" / "shard_00001" / "shard.json").is_file()
    _assert_tree(tmp_path / "data", file_mode, dir_mode)


def test_retrieval_cache_folder_is_private_its_files_follow_the_umask(tmp_path, modes):
    faiss = pytest.importorskip("faiss")
    import numpy as np

    from impedance_diffusion.retrieval.index import DescriptionIndex, IndexEntry

    file_mode, dir_mode = modes
    flat = faiss.IndexFlatIP(2)
    flat.add(np.array([[1.0, 0.0]], dtype=np.float32))
    index = DescriptionIndex(flat, [IndexEntry("a box", "class", "box", ("box",))], {"format_version": 1})
    cache = tmp_path / "cache" / "rag"
    index.save(cache)
    assert _mode(cache) == 0o700
    assert _mode(cache.parent) == dir_mode
    assert {p.name: _mode(p) for p in cache.iterdir()} == {
        "index.faiss": file_mode,
        "metadata.json": file_mode,
    }
    cache.chmod(0o750)  # an existing folder keeps the mode its owner gave it
    index.save(cache)
    assert _mode(cache) == 0o750


def test_make_private_dir_under_a_permissive_umask(tmp_path):
    old = os.umask(0)
    try:
        folder = make_private_dir(tmp_path / "p" / "q")
    finally:
        os.umask(old)
    assert _mode(folder) == 0o700 and _mode(folder.parent) == 0o777
