"""Output paths fail early and in one line, interrupts keep finished work, files stay where they belong.

Every case goes through ``impedance_diffusion.cli.main.main``. Bad ``--out`` paths must be refused before any
expensive work: the entry points of that work (planner construction, the flight backend, the embedder, data
generation, training, evaluation, rendering) are replaced by tripwires that fail the test when reached.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import stat
from pathlib import Path
from types import SimpleNamespace

import pytest

from impedance_diffusion import atomic_io
from impedance_diffusion.cli.main import main
from impedance_diffusion.errors import BackendError

from ..conftest import PAPER_SCENARIOS

E1 = PAPER_SCENARIOS / "e1_a.yaml"
E8 = PAPER_SCENARIOS / "e8_a.yaml"


class ExpensiveWorkStarted(BaseException):
    """Raised by a tripwire: a verb started its work although its output path is unusable."""


TRIPWIRES = (
    ("impedance_diffusion.planning.scenario_planning", "make_planner"),
    ("impedance_diffusion.flight.loop", "SimulatedBackend"),
    ("impedance_diffusion.retrieval.embedder", "SentenceEmbedder"),
    ("impedance_diffusion.data.generate", "generate_split"),
    ("impedance_diffusion.training.loop", "train"),
    ("impedance_diffusion.evaluation.planner_eval", "evaluate_planner"),
    ("impedance_diffusion.evaluation.rag_eval", "evaluate_rag"),
    ("impedance_diffusion.cli.eval", "make_scene_reader"),
    ("impedance_diffusion.cli.world", "render_topview"),
    ("impedance_diffusion.world.render", "render_topview"),
    ("impedance_diffusion.world.scenario_schema", "scenario_json_schema_text"),
)


#: Modules the verbs import lazily that bind a tripwired name at import: imported before the tripwires are set,
#: so they never keep a tripwire after the test.
EAGER_IMPORTS = (
    "impedance_diffusion.pipeline",
    "impedance_diffusion.evaluation.campaign",
    "impedance_diffusion.evaluation.planner_cases",
    "impedance_diffusion.evaluation.rag_eval",
    "impedance_diffusion.retrieval.retriever",
    "impedance_diffusion.retrieval.index",
    "impedance_diffusion.data.sample",
    "impedance_diffusion.perception.detector_eval",
)


@pytest.fixture
def tripwires(monkeypatch):
    """Make every expensive entry point raise :class:`ExpensiveWorkStarted`."""
    import importlib

    def trip(*_args, **_kwargs):
        raise ExpensiveWorkStarted

    for module in EAGER_IMPORTS:
        importlib.import_module(module)
    for module, name in TRIPWIRES:
        monkeypatch.setattr(importlib.import_module(module), name, trip)


def _writes_refused(folder: Path) -> bool:
    try:
        probe = folder / ".probe"
        probe.write_text("x")
    except OSError:
        return True
    probe.unlink()
    return False


def read_only_folder(tmp_path: Path) -> Path:
    """An existing folder this process cannot write into (chmod 0o555, or /sys where chmod does not bind)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    if _writes_refused(folder):
        return folder
    folder.chmod(0o755)  # root ignores the mode: use a kernel file system that refuses new files
    system = Path("/sys")
    if system.is_dir() and _writes_refused(system):
        return system
    pytest.skip("no folder refuses writes here (running as root without a read-only /sys)")


def bad_folder(kind: str, tmp_path: Path) -> Path:
    if kind == "file":
        path = tmp_path / "taken"
        path.write_text("a file, not a folder\n")
        return path
    if kind == "parent_file":
        (tmp_path / "plain").write_text("x\n")
        return tmp_path / "plain" / "out"
    if kind == "read_only":
        return read_only_folder(tmp_path)
    if kind == "read_only_parent":
        return read_only_folder(tmp_path) / "impdiff-out"
    raise ValueError(kind)


def bad_file(kind: str, tmp_path: Path, suffix: str) -> Path:
    if kind == "folder":
        path = tmp_path / f"taken{suffix}"
        path.mkdir()
        return path
    if kind == "parent_file":
        (tmp_path / "plain").write_text("x\n")
        return tmp_path / "plain" / f"out{suffix}"
    if kind == "read_only":
        return read_only_folder(tmp_path) / f"out{suffix}"
    raise ValueError(kind)


FOLDER_VERBS = {
    "plan": lambda out: ["plan", "--scenario", str(E1), "--planner", "astar", "--out", out],
    "fly": lambda out: [
        "fly",
        str(E8),
        "--planner",
        "astar",
        "--semantics",
        "table",
        "--out",
        out,
        "--no-animation",
    ],
    "campaign": lambda out: [
        "campaign",
        "--scenarios",
        str(E1),
        "--runs",
        "1",
        "--planner",
        "astar",
        "--out",
        out,
    ],
    "demo": lambda out: ["demo", "--planner", "astar", "--out", out],
    "rag build": lambda out: ["rag", "build", "--index-dir", out],
    "data generate": lambda out: [
        "data",
        "generate",
        "--split",
        "val",
        "--n",
        "2",
        "--workers",
        "1",
        "--out",
        out,
    ],
    "train": lambda out: ["train", "--data", "no-such-data", "--out", out],
}
FILE_VERBS = {
    "eval planner": (
        ".json",
        lambda out: [
            "eval",
            "planner",
            "--planner",
            "astar",
            "--scenarios",
            str(PAPER_SCENARIOS),
            "--out",
            out,
        ],
    ),
    "eval rag": (".json", lambda out: ["eval", "rag", "--out", out]),
    "scenario render": (".png", lambda out: ["scenario", "render", str(E1), "--out", out]),
    "scenario schema": (".json", lambda out: ["scenario", "schema", "--out", out]),
}


def temp_files(*roots: Path) -> list[Path]:
    """Temporary files of the atomic writer (and its writability probe) left under ``roots``."""
    found = []
    for root in roots:
        if root.is_dir() and root != Path("/sys"):
            found += [p for p in root.rglob(f"*{atomic_io.TEMP_SUFFIX}")]
    return found


def assert_one_line_error(err: str, path: Path) -> None:
    # a progress bar left open can share the error's line: the error is what follows the prefix
    lines = [line.split("impdiff: error:", 1)[1] for line in err.splitlines() if "impdiff: error:" in line]
    assert len(lines) == 1, err
    assert str(path) in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("kind", ["file", "parent_file", "read_only", "read_only_parent"])
@pytest.mark.parametrize("verb", sorted(FOLDER_VERBS))
def test_bad_output_folder_is_one_line_before_any_work(verb, kind, tmp_path, capsys, tripwires):
    out = bad_folder(kind, tmp_path)
    before = out.read_text() if out.is_file() else None
    assert main(FOLDER_VERBS[verb](str(out))) == 2
    captured = capsys.readouterr()
    assert_one_line_error(captured.err, out)
    assert "built" not in captured.out and "wrote" not in captured.out
    if before is not None:
        assert out.read_text() == before  # a file where the folder belongs is left alone
    assert temp_files(tmp_path) == []


@pytest.mark.parametrize("kind", ["folder", "parent_file", "read_only"])
@pytest.mark.parametrize("verb", sorted(FILE_VERBS))
def test_bad_output_file_is_one_line_before_any_work(verb, kind, tmp_path, capsys, tripwires):
    suffix, command = FILE_VERBS[verb]
    out = bad_file(kind, tmp_path, suffix)
    assert main(command(str(out))) == 2
    captured = capsys.readouterr()
    assert_one_line_error(captured.err, out)
    assert "wrote" not in captured.out
    if kind == "folder":
        assert out.is_dir() and list(out.iterdir()) == []
    assert temp_files(tmp_path) == []


@pytest.fixture
def full_disk(monkeypatch):
    """Every atomic write fails as on a full disk (at fsync, after the temporary file holds data)."""

    def no_space(_fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic_io.os, "fsync", no_space)


ENOSPC_COMMANDS = {
    "plan": lambda out: FOLDER_VERBS["plan"](str(out)),
    "fly": lambda out: FOLDER_VERBS["fly"](str(out)) + ["--max-time-s", "2"],
    "campaign": lambda out: FOLDER_VERBS["campaign"](str(out)) + ["--write-flights", "none"],
    "data generate": lambda out: FOLDER_VERBS["data generate"](str(out)),
    "scenario render": lambda out: ["scenario", "render", str(E1), "--out", str(out / "scene.png")],
    "scenario schema": lambda out: ["scenario", "schema", "--out", str(out / "schema.json")],
}


@pytest.mark.parametrize("verb", sorted(ENOSPC_COMMANDS))
def test_full_disk_is_one_line_and_leaves_no_temp_files(verb, tmp_path, capsys, full_disk):
    out = tmp_path / "out"
    assert main(ENOSPC_COMMANDS[verb](out)) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, out)
    assert os.strerror(errno.ENOSPC) in err
    assert temp_files(tmp_path) == []


def test_flight_is_not_flown_into_a_file(tmp_path, capsys, monkeypatch):
    import impedance_diffusion.flight.loop as loop

    built = []
    monkeypatch.setattr(loop, "SimulatedBackend", lambda *a, **k: built.append(a))
    out = tmp_path / "flight"
    out.write_text("")
    assert main(FOLDER_VERBS["fly"](str(out))) == 2
    assert built == [] and "is a file" in capsys.readouterr().err


def _scenario_named(tmp_path: Path, name: str, file: str = "s.yaml") -> Path:
    text = E1.read_text().replace("name: E1_A", f"name: {json.dumps(name)}", 1)
    path = tmp_path / file
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "a/../../../b", "..", "nul\u0000\u001b[2J", "n" * 300])
def test_campaign_scenario_name_cannot_leave_out(name, tmp_path, capsys, monkeypatch):
    from impedance_diffusion.flight import plots

    for writer in ("plot_top_view", "plot_time_series", "write_animation"):  # where files go, not the plots
        monkeypatch.setattr(plots, writer, lambda *_args: None)
    work = tmp_path / "deep" / "er"
    work.mkdir(parents=True)
    scenario = _scenario_named(work, name)
    out = work / "out"
    code = main(
        ["campaign", "--scenarios", str(scenario), "--runs", "1", "--planner", "astar", "--out", str(out)]
    )
    assert code == 0, capsys.readouterr().err
    runs = [p.parent for p in out.rglob("trajectory.csv")]
    assert len(runs) == 1
    folder = runs[0].parent
    assert folder.parent == out / "flights" and folder.resolve().is_relative_to(out.resolve())
    assert len(folder.name) <= atomic_io.MAX_SAFE_NAME_CHARS and not folder.name.startswith(".")
    outside = {p for p in tmp_path.rglob("*") if not p.is_relative_to(out)}
    assert outside == {tmp_path / "deep", work, scenario}
    assert not Path("/abs").exists()


def _index(folder: Path, file: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    index = folder / "index.yaml"
    index.write_text(f"configurations:\n  - file: {json.dumps(file)}\n    type: E1\n")
    return index


@pytest.mark.parametrize("entry", ["../../../../../../../../etc/passwd", "/etc/passwd", "link.yaml"])
def test_index_entry_outside_its_folder_is_refused_without_its_content(entry, tmp_path, capsys):
    index = _index(tmp_path / "idx", entry)
    (tmp_path / "idx" / "link.yaml").symlink_to("/etc/passwd")
    out = tmp_path / "out"
    code = main(["campaign", "--scenarios", str(index), "--planner", "astar", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "outside the index's folder" in err and "--allow-outside-index" in err
    assert "root:" not in err and len(err.strip().splitlines()) == 1
    assert not (out / "summary.json").exists()


def test_index_entry_outside_allowed_on_request_still_never_prints_content(tmp_path, capsys):
    index = _index(tmp_path / "idx", "/etc/passwd")
    code = main(
        [
            "campaign",
            "--scenarios",
            str(index),
            "--planner",
            "astar",
            "--out",
            str(tmp_path / "o"),
            "--allow-outside-index",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "/etc/passwd" in err and "root:" not in err and "Traceback" not in err


def test_index_entry_outside_allowed_on_request_is_flown(tmp_path, capsys):
    index = _index(tmp_path / "idx", str(E1))
    out = tmp_path / "o"
    argv = [*CAMPAIGN[:4], "1", "--planner", "astar", "--write-flights", "none", "--out", str(out)]
    argv[2] = str(index)
    assert main(argv) == 2
    assert main([*argv, "--allow-outside-index"]) == 0
    assert json.loads((out / "summary.json").read_text())["runs"] == 1


class FlyAndThen:
    """The campaign's ``fly`` wrapped: after ``after`` flights, ``action(run)`` (interrupt, fail, ...)."""

    def __init__(self, after: int, action):
        from impedance_diffusion.evaluation import campaign

        self.real, self.after, self.action, self.calls = campaign.fly, after, action, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        if self.calls > self.after:
            return self.action(self, args, kwargs)
        return self.real(*args, **kwargs)


def _ctrl_c(_wrapper, _args, _kwargs):
    raise KeyboardInterrupt


def _sigterm(wrapper, args, kwargs):
    os.kill(os.getpid(), signal.SIGTERM)
    return wrapper.real(*args, **kwargs)  # the handler raises before this flight begins


CAMPAIGN = [
    "campaign",
    "--scenarios",
    str(E1),
    "--runs",
    "5",
    "--planner",
    "astar",
    "--write-flights",
    "none",
]


@pytest.mark.parametrize("stop", [_ctrl_c, _sigterm], ids=["ctrl-c", "sigterm"])
def test_interrupted_campaign_keeps_the_finished_runs(stop, tmp_path, capsys, monkeypatch):
    from impedance_diffusion.evaluation import campaign

    monkeypatch.setattr(campaign, "fly", FlyAndThen(2, stop))
    previous = signal.getsignal(signal.SIGTERM)
    out = tmp_path / "out"
    assert main([*CAMPAIGN, "--out", str(out)]) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["runs"] == 2 and len(summary["per_run"]) == 2
    assert (out / "report.md").read_text().startswith("# Flight campaign")
    assert signal.getsignal(signal.SIGTERM) == previous  # the campaign's handler is gone again
    assert "interrupted" in capsys.readouterr().err


def _backend_failure(_wrapper, _args, _kwargs):
    raise BackendError("radio link lost")


def _collided(wrapper, args, kwargs):
    result = wrapper.real(*args, **kwargs)
    result.metrics["collisions"] = 1
    return result


@pytest.mark.parametrize("trouble", [_backend_failure, _collided], ids=["failed", "collided"])
@pytest.mark.parametrize("allow", [False, True], ids=["strict", "allow-failures"])
def test_campaign_exit_status_counts_failed_and_collided_runs(trouble, allow, tmp_path, monkeypatch):
    from impedance_diffusion.evaluation import campaign

    monkeypatch.setattr(campaign, "fly", FlyAndThen(1, trouble))
    out = tmp_path / "out"
    argv = [*CAMPAIGN[:4], "2", "--planner", "astar", "--write-flights", "none", "--out", str(out)]
    assert main([*argv, "--allow-failures"] if allow else argv) == (0 if allow else 1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 2 and summary["interrupted"] is False
    assert summary["successes"] == 1 or summary["runs_with_collision"] == 1


def test_interrupted_planner_evaluation_writes_the_cases_done(tmp_path, monkeypatch):
    from impedance_diffusion.evaluation import planner_eval

    calls = []

    class StopsAfterFour(planner_eval.AStarPlanner):
        def plan_on_grid(self, *args, **kwargs):
            calls.append(1)
            if len(calls) > 4:
                raise KeyboardInterrupt
            return super().plan_on_grid(*args, **kwargs)

    monkeypatch.setattr(planner_eval, "AStarPlanner", StopsAfterFour)
    out = tmp_path / "eval.json"
    argv = ["eval", "planner", "--planner", "astar", "--scenarios", str(PAPER_SCENARIOS), "--out", str(out)]
    assert main(argv) == 130
    result = json.loads(out.read_text())
    assert result["interrupted"] is True and result["num_cases"] == 4 and len(result["per_sample"]) == 4
    assert result["num_cases_requested"] == 20 and result["aggregate"]["generation_rate"] == 1.0


def test_interrupted_rag_evaluation_writes_the_configurations_done(tmp_path, monkeypatch):
    from impedance_diffusion.cli import eval as cli_eval
    from impedance_diffusion.evaluation import rag_eval

    calls = []

    def perceive_then_stop(_image, _reader, _retriever, _to_metres, obstacles):
        calls.append(1)
        if len(calls) > 2:
            raise KeyboardInterrupt
        return SimpleNamespace(
            assignments=[SimpleNamespace(obstacle_name=o.name, class_name=o.kind) for o in obstacles]
        )

    monkeypatch.setattr(cli_eval, "make_scene_reader", lambda _args: object())
    monkeypatch.setattr(cli_eval, "make_retriever", lambda _args: object())
    monkeypatch.setattr(rag_eval, "perceive", perceive_then_stop)
    out = tmp_path / "rag.json"
    assert main(["eval", "rag", "--out", str(out)]) == 130
    result = json.loads(out.read_text())
    assert result["interrupted"] is True and result["configs_correct"] == 2 and len(result["configs"]) == 2
    assert "query_accuracy" not in result


class FakeEmbedder:
    """A tiny deterministic embedder (no model download): 8-dim unit vectors from the text's bytes."""

    model_name = "fake-embedder"
    fingerprint = "fake-embedder:1"
    dim = 8

    def encode(self, texts):
        import numpy as np

        rows = []
        for text in texts:
            v = np.frombuffer(text.encode().ljust(8, b"_")[:8], dtype=np.uint8).astype(np.float32) + 1
            rows.append(v / np.linalg.norm(v))
        return np.stack(rows)


@pytest.mark.parametrize("why", ["full_disk", "untrusted"])
def test_rag_build_never_says_built_when_nothing_was_saved(why, tmp_path, capsys, monkeypatch):
    from impedance_diffusion.retrieval import embedder

    monkeypatch.setattr(embedder, "SentenceEmbedder", FakeEmbedder)
    folder = tmp_path / "cache"
    if why == "full_disk":
        monkeypatch.setattr(
            atomic_io.os, "fsync", lambda _fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left"))
        )
    else:
        folder.mkdir()
        folder.chmod(0o777)  # writable by others: not trusted, so the index is not saved there
    assert main(["rag", "build", "--index-dir", str(folder)]) == 2
    captured = capsys.readouterr()
    assert "built" not in captured.out
    assert_one_line_error(captured.err, folder)
    assert not (folder / "metadata.json").exists() and temp_files(tmp_path) == []


def test_rag_build_saves_and_says_built(tmp_path, capsys, monkeypatch):
    from impedance_diffusion.retrieval import embedder

    monkeypatch.setattr(embedder, "SentenceEmbedder", FakeEmbedder)
    folder = tmp_path / "new" / "cache"
    assert main(["rag", "build", "--index-dir", str(folder)]) == 0
    assert "built" in capsys.readouterr().out and (folder / "metadata.json").is_file()
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700


def test_output_folder_parents_are_created(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "c"
    assert main(["plan", "--scenario", str(E1), "--planner", "astar", "--out", str(out)]) == 0
    assert (out / "plan.json").is_file() and temp_files(tmp_path) == []


def test_full_disk_while_writing_a_data_shard_is_one_line(tmp_path, capsys, monkeypatch):
    real = Path.write_bytes

    def no_space_for_arrays(self, data):
        if self.suffix == ".npy":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", no_space_for_arrays)
    out = tmp_path / "data"
    assert main(FOLDER_VERBS["data generate"](str(out))) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, out)
    assert os.strerror(errno.ENOSPC) in err and not (out / "val" / "manifest.json").exists()


@pytest.mark.parametrize("entry", ["../../../../../../../../etc/passwd", "/etc/passwd", "link.yaml"])
def test_eval_planner_index_entry_outside_its_folder_is_refused(entry, tmp_path, capsys):
    index = _index(tmp_path / "idx", entry)
    (tmp_path / "idx" / "link.yaml").symlink_to("/etc/passwd")
    code = main(["eval", "planner", "--planner", "astar", "--scenarios", str(index.parent)])
    err = capsys.readouterr().err
    assert code == 2 and "outside the index's folder" in err and "--allow-outside-index" in err
    assert "root:" not in err and len(err.strip().splitlines()) == 1
