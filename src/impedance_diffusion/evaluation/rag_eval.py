"""VLM-RAG evaluation: the 20 paper configurations end to end, the query set, and the detector.

Ctrl-C or SIGTERM during :func:`evaluate_rag` raises
:class:`~impedance_diffusion.evaluation.interrupts.Interrupted` whose ``partial`` holds the parts finished so far
(configurations scored one by one), marked interrupted.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from impedance_diffusion.assets import paper_scenarios_dir
from impedance_diffusion.errors import InputError
from impedance_diffusion.evaluation.index_paths import resolve_index_entry
from impedance_diffusion.evaluation.interrupts import Interrupted, sigterm_as_interrupt
from impedance_diffusion.perception.base import SceneReader
from impedance_diffusion.planning.scenario_planning import scenario_camera
from impedance_diffusion.retrieval.retriever import Retriever, evaluate_queries
from impedance_diffusion.semantics.perceive import perceive
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario
from impedance_diffusion.yaml_io import read_scenario_index

#: The paper's VLM-RAG retrieval accuracy over its 20 configurations (18 of 20).
PAPER_CONFIG_ACCURACY = 0.90


def default_scenarios_dir() -> Path:
    """The packaged paper scenarios (``impedance_diffusion/scenarios/paper``)."""
    return paper_scenarios_dir()


def config_accuracy(
    reader: SceneReader,
    retriever: Retriever,
    scenarios_dir: str | Path | None = None,
    image_px: int = 128,
    rows: list[dict] | None = None,
    allow_outside_index: bool = False,
) -> dict:
    """Share of paper configurations where every obstacle gets its own class's parameter set.

    Each configuration is rendered top-down, read by ``reader``, retrieved and associated to the scenario's
    obstacles; it counts as correct when every obstacle's assigned class equals its true class.

    Args:
        reader: the scene reader.
        retriever: the impedance retriever.
        scenarios_dir: folder with ``index.yaml``; the packaged paper scenarios when None.
        image_px: side of the rendered top view in pixels.
        rows: list the per-configuration rows are appended to as they are scored (kept on interrupt).
        allow_outside_index: accept index entries outside the folder.
    """
    folder = Path(scenarios_dir) if scenarios_dir else default_scenarios_dir()
    index_path = folder / "index.yaml"
    if not index_path.is_file():
        raise InputError(f"{index_path}: scenario index not found (pass --scenarios)")
    rows = [] if rows is None else rows
    for i, (file, kind) in enumerate(read_scenario_index(index_path)):
        entry = resolve_index_entry(index_path, file, f"configurations[{i}].file", allow_outside_index)
        scenario = load_scenario(entry)
        camera = scenario_camera(scenario, image_px)
        image = render_topview(scenario, camera)
        result = perceive(image, reader, retriever, camera.pixels_to_metres, scenario.obstacles)
        wrong = [
            (a.obstacle_name, o.kind, a.class_name)
            for a, o in zip(result.assignments, scenario.obstacles, strict=True)
            if a.class_name != o.kind
        ]
        rows.append(
            {
                "file": file,
                "type": kind,
                "correct": not wrong,
                "wrong": [{"obstacle": n, "true": t, "assigned": c} for n, t, c in wrong],
            }
        )
    return _config_scores(rows)


def _config_scores(rows: list[dict]) -> dict:
    return {
        "config_accuracy": float(np.mean([r["correct"] for r in rows])) if rows else None,
        "configs_correct": int(sum(r["correct"] for r in rows)),
        "configs": rows,
    }


def query_latency_ms(retriever: Retriever, repeats: int = 50) -> dict:
    """Median and p95 time of one uncached retrieval query (model already loaded)."""
    retriever.query(["warm up"])
    times = []
    for i in range(repeats):
        text = f"a rigid obstacle number {i} next to the route"
        t0 = time.perf_counter()
        retriever.query([text])
        times.append((time.perf_counter() - t0) * 1000)
    return {"query_ms_median": float(np.median(times)), "query_ms_p95": float(np.percentile(times, 95))}


def evaluate_rag(
    reader,
    retriever: Retriever,
    scenarios_dir: str | Path | None = None,
    detector_scenes: int = 300,
    detector: bool = True,
    allow_outside_index: bool = False,
) -> dict:
    """``config_accuracy`` (paper: 0.90), ``query_accuracy``, detector class F1 and position error, latency.

    Raises:
        Interrupted: Ctrl-C or SIGTERM; ``partial`` holds the parts finished so far (``"interrupted": True``).
    """
    out: dict = {"paper_config_accuracy": PAPER_CONFIG_ACCURACY}
    rows: list[dict] = []
    try:
        with sigterm_as_interrupt():
            _evaluate(
                out, rows, reader, retriever, scenarios_dir, detector_scenes, detector, allow_outside_index
            )
    except KeyboardInterrupt as exc:
        if "configs" not in out:
            out.update(_config_scores(rows))
        out["interrupted"] = True
        raise Interrupted(out, "RAG evaluation interrupted") from exc
    out["interrupted"] = False
    return out


def _evaluate(
    out: dict,
    rows: list[dict],
    reader,
    retriever: Retriever,
    scenarios_dir: str | Path | None,
    detector_scenes: int,
    detector: bool,
    allow_outside_index: bool,
) -> None:
    """The parts of :func:`evaluate_rag`, each added to ``out`` once done."""
    scores = config_accuracy(
        reader, retriever, scenarios_dir, rows=rows, allow_outside_index=allow_outside_index
    )
    out.update(scores)
    queries = evaluate_queries(retriever)
    out.update(
        {
            "query_accuracy": queries["query_accuracy"],
            "num_queries": queries["n"],
            "query_failures": queries["failures"],
        }
    )
    out.update(query_latency_ms(retriever))
    if detector:
        from impedance_diffusion.perception.detector_eval import DetectorEvalConfig, evaluate_detector

        scores = evaluate_detector(reader, DetectorEvalConfig(num_images=detector_scenes)).to_dict()
        out.update({f"detector_{k}": v for k, v in scores.items()})
