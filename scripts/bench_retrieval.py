"""Time retrieval queries with the sentence model loaded: uncached (a new text) and cached (a repeated text).

Usage: python scripts/bench_retrieval.py [--repeats N] [--json PATH]

Run it on an idle machine; the numbers go to docs/benchmarks.md (target: < 20 ms median uncached).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.evaluation.rag_eval import query_latency_ms
from impedance_diffusion.retrieval.retriever import Retriever


def cached_query_ms(retriever: Retriever, repeats: int) -> dict[str, float]:
    """Median and p95 time of a query whose embedding is already cached, milliseconds."""
    text = "a red office chair"
    retriever.query([text], k=3)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        retriever.query([text], k=3)
        times.append((time.perf_counter() - t0) * 1e3)
    return {
        "cached_query_ms_median": float(np.median(times)),
        "cached_query_ms_p95": float(np.percentile(times, 95)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    retriever = Retriever(use_cache=False)
    retriever.query(["warm up"])
    results = {"load_s": round(time.perf_counter() - t0, 3)}
    results.update(query_latency_ms(retriever, args.repeats))
    results.update(cached_query_ms(retriever, args.repeats))
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        write_json_atomic(args.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
