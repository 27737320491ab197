"""``docs/claims.md``: the paper's claims measured, their sensitivity to decisions, the bench.

Usage (from the checkout's root)::

    python -m softarm_fmu.studies.claims_report [--seeds 100] [--workers 2] [--docs docs] [--out out/claims]

1. co-simulates the claims matrix (:func:`softarm_fmu.studies.claims.evaluate_claims`: fig5-fig7,
   MFI and EFP, FMI 2.0 and 3.0, default and ideal actuators, MFI with ``lambda = 0``) in tip
   mode (the paper's avoidance) and in body mode (whole-body avoidance);
2. evaluates the same claims with the MFI field's sensitivity variants (a unit current, the
   first author's head-on rule: :data:`runs.SENSITIVITY`);
3. runs the bench (:func:`softarm_fmu.studies.bench.run_bench`, its rows in memory) on every
   distribution in every avoidance mode, and re-runs the environments that expose defects;
4. writes the figures (``docs/img/*.png``) and ``docs/claims.md``, stamped with the command
   and the commit (:func:`softarm_fmu.resources.source_commit`).

The runs are :mod:`.runs`, the text :mod:`.markdown`, the pictures :mod:`.figures`; every number
in the document comes from the runs, the words around them from :mod:`.markdown`.
``tests/test_claims.py`` regenerates the claims' tables of a deterministic subset and fails
when ``docs/claims.md`` no longer holds them.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

__all__ = ["COMMAND", "main", "generate"]

#: The command that regenerates ``docs/claims.md`` (from the checkout's root).
COMMAND = "python -m softarm_fmu.studies.claims_report"


def generate(docs: Path, out: Path, seeds: int = 100, workers: int = 1, command: str = COMMAND,
             traces: Sequence[tuple[str, int]] | None = None, cache: Any = None,
             distributions: Sequence[str] | None = None, progress: bool = True,
             fmu_paths: Any = None) -> tuple[str, bool]:
    """Run everything and write ``docs/claims.md``, ``docs/img/*.png`` and ``out/*.json``.

    ``cache``: a :class:`~softarm_fmu.studies.claims.RunCache` to reuse and ``fmu_paths`` the FMUs
    (tests; default: built); ``traces``:
    ``(distribution, seed)`` to trace (default :func:`runs.pick_traces`).  Returns the
    document and whether every claim holds in tip mode.
    """
    from ...outdir import json_safe
    from ...resources import source_commit
    from ..bench import write_csv
    from . import figures, markdown, runs

    commit = source_commit()  # before anything is written (a tracked file written would read as a change)
    docs, out = Path(docs), Path(out)
    (docs / "img").mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    data = runs.collect(seeds, workers, cache=cache, traces=traces, distributions=distributions,
                        progress=progress, fmu_paths=fmu_paths)
    figs = figures.write_all(data, docs / "img")
    text = markdown.document(data, command, commit)
    (docs / "claims.md").write_text(text)
    (out / "claims.json").write_text(json.dumps(json_safe(data.claims_dict()), indent=1) + "\n")
    (out / "traces.json").write_text(json.dumps(json_safe(data.traces), indent=1) + "\n")
    (out / "bench-summary.json").write_text(
        json.dumps(json_safe({d: b.summary for d, b in data.benches.items()}), indent=1) + "\n")
    for d, b in data.benches.items():
        write_csv(b.rows, out / f"bench-{d}-runs.csv")
    for p in [docs / "claims.md", *figs]:
        print(p)
    return text, data.tip_passed


def main(argv: Sequence[str] | None = None, prog: str = COMMAND) -> int:
    """The command line; ``prog`` is the command stamped into the document."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="bench environments per distribution (default 100)")
    ap.add_argument("--workers", type=int, default=1, help="bench worker processes (default 1)")
    ap.add_argument("--docs", default="docs", help="where claims.md and img/ go (default docs/)")
    ap.add_argument("--out", default=str(Path("out") / "claims"), help="JSON and CSV outputs (default out/claims)")
    ap.add_argument("--trace", action="append", default=None, metavar="DIST:SEED",
                    help="bench environment to trace with MFI in tip mode (default: clutter:73 and one "
                         "paper-distribution MFI failure per mechanism)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    traces = None if args.trace is None else [(t.split(":")[0], int(t.split(":")[1])) for t in args.trace]
    command = " ".join([prog, *argv])
    _, ok = generate(Path(args.docs), Path(args.out), args.seeds, args.workers, command, traces)
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0 if ok else 1
