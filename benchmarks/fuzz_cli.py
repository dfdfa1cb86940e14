"""Seeded mutation run over the example jobs through the CLI (issue #15): counts of clean errors,
valid proofs and anything else (which must be 0).

Mutants of ``examples/card.tif`` (proof and preflight), a plate of ``examples/card-plates``, the test
PDF and ``profiles/press/FOGRA39.icc`` (as ``--press``): truncations, seeded byte flips and header
field edits; every run in-process through ``inkproof.cli.main``, a sample again as a separate
process (``--subprocess``). What counts as clean is in ``tests/fuzz_helpers.py``. A finding is
reproduced by its seed and index: ``fuzz_helpers.mutant(seed, index)``.

    .venv/bin/python benchmarks/fuzz_cli.py [--count N] [--seed S] [--subprocess K] [--targets pdf,icc] [--quick]

Prints one line per 'other' run as it happens, the counts line, and as its last line one JSON
object (``tried``, ``clean_error``, ``valid_proof``, ``other``, ``others``, peak RSS, seconds).
Exit status 1 when any run was 'other' or a peak RSS passed 2 GB.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import fuzz_helpers  # noqa: E402

#: The CI run (tests/test_fuzz_cli.py) and --quick: 40 mutants (8 per target), 2 of them again as
#: processes (a valid proof and a clean error): 15 s of CPU, ≈ 40 s on a 2-core machine under load.
QUICK_COUNT, QUICK_SUBPROCESS = 40, 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=300, help="mutants to run (default 300)")
    ap.add_argument("--seed", type=int, default=15, help="seed of the mutants (default 15)")
    ap.add_argument("--subprocess", type=int, default=5, help="runs repeated as separate processes")
    ap.add_argument("--targets", default=",".join(fuzz_helpers.TARGETS),
                    help=f"comma-separated, from {','.join(fuzz_helpers.TARGETS + fuzz_helpers.EXTRA_TARGETS)} "
                         f"(default: {','.join(fuzz_helpers.TARGETS)})")
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_COUNT} mutants, {QUICK_SUBPROCESS} processes")
    args = ap.parse_args(argv)
    count, samples = (QUICK_COUNT, QUICK_SUBPROCESS) if args.quick else (args.count, args.subprocess)
    tty = sys.stdout.isatty()

    def progress(done, total, mutant, outcome):
        if outcome.kind == "other":
            print(f"\nOTHER {mutant.label}: exit {outcome.exit_code}: {outcome.reason}", flush=True)
        if tty:
            bar = "#" * (30 * done // total)
            print(f"\r[{bar:<30}] {done}/{total}", end="", flush=True)

    targets = tuple(t for t in args.targets.split(",") if t)
    unknown = set(targets) - set(fuzz_helpers.TARGETS + fuzz_helpers.EXTRA_TARGETS)
    if unknown or not targets:
        ap.error(f"unknown targets {sorted(unknown)}")
    result = fuzz_helpers.campaign(args.seed, count, subprocess_samples=samples, targets=targets,
                                   progress=progress)
    if tty:
        print()
    print(result.pop("line"))
    print(json.dumps(result))
    too_big = max(result["in_process_peak_rss_mb"], result["children_peak_rss_mb"]) * 2**20 > \
        fuzz_helpers.MAX_RSS_BYTES
    return 1 if result["other"] or too_big else 0


if __name__ == "__main__":
    sys.exit(main())
