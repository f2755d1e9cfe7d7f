"""Fuzz counts per format: many seeded mutants through ``dancecap info|convert|check``.

Issue 13's closing figures.  For each format (``tests/fuzz_corpus.py``: one or
two real files from ``../shared/data`` cut short and mutated) every mutant is
run through the CLI in a subprocess under a 1 GB address-space limit and a
10 s timeout, and judged by ``fuzz_corpus.RULE``.  Prints per format the
mutants, CLI runs, exit-code counts, the slowest run, the largest child
(ru_maxrss) and the failing mutants; each failing mutant is saved with a
WHAT.txt (mutation, failed rules) under ``--save`` for reproduction.

    .venv/bin/python benchmarks/fuzz_report.py --mutants 200
    .venv/bin/python benchmarks/fuzz_report.py --mutants 50 --formats bvh ktake --json
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import fuzz_corpus  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mutants", type=int, default=100, help="mutants per format (100)")
    parser.add_argument("--formats", nargs="+", default=list(fuzz_corpus.FORMATS),
                        choices=fuzz_corpus.FORMATS)
    parser.add_argument("--seed", type=int, default=13)
    parser.add_argument("--workers", type=int, default=2, help="CLI runs at a time (2)")
    parser.add_argument("--save", type=Path, default=Path("/tmp/dancecap_fuzz_failures"),
                        help="folder for the failing mutants (default %(default)s)")
    parser.add_argument("--code", type=Path, default=fuzz_corpus.CODE,
                        help="the dancecap to run (default this checkout; e.g. a folder from "
                             "'git archive HEAD | tar -x -C DIR' to fuzz a commit)")
    parser.add_argument("--json", action="store_true", help="also print one JSON object")
    args = parser.parse_args()
    fuzz_corpus.CODE = args.code.resolve()

    rows, summary = [], {}
    print(f"code: {fuzz_corpus.CODE}\nrule: {fuzz_corpus.RULE}\n")
    header = (f"{'format':<13} {'mutants':>7} {'runs':>5}  {'exit codes':<24} {'max s':>6} "
              f"{'max MB':>7} {'failing':>7}")
    print(header)
    started = time.monotonic()
    for fmt in args.formats:
        if not fuzz_corpus.available(fmt):
            print(f"{fmt}: source missing, skipped")
            continue
        with tempfile.TemporaryDirectory(prefix=f"fuzz_{fmt}_") as tmp:
            try:
                verdicts = fuzz_corpus.run_corpus(fmt, args.mutants, Path(tmp), seed=args.seed,
                                                  workers=args.workers)
            except RuntimeError as exc:  # the unmutated file itself fails: nothing to judge
                print(f"{fmt}: {str(exc).splitlines()[0]} ... {str(exc).splitlines()[-1]}")
                rows.append({"format": fmt, "mutants": 0, "runs": 0, "failing": 1,
                             "failures": []})
                continue
        runs = [r for v in verdicts for r in v.runs]
        codes = collections.Counter(("timeout" if r.timed_out else r.returncode) for r in runs)
        failing = [v for v in verdicts if v.failures]
        saved = [(v, fuzz_corpus.save_failure(v, args.save, k))
                 for k, v in enumerate(verdicts) if v.failures]
        row = {
            "format": fmt, "mutants": len(verdicts), "runs": len(runs),
            "exit_codes": {str(k): n for k, n in sorted(codes.items(), key=str)},
            "max_s": max(r.seconds for r in runs),
            "max_rss_mb": max(r.maxrss_bytes for r in runs) / 2**20,
            "failing": len(failing),
            "failures": [{"mutant": str(p), "mutation": v.mutant.mutation,
                          "failed": v.failures} for v, p in saved],
        }
        rows.append(row)
        summary[fmt] = row
        codes_text = " ".join(f"{k}:{n}" for k, n in row["exit_codes"].items())
        print(f"{fmt:<13} {row['mutants']:>7} {row['runs']:>5}  {codes_text:<24} "
              f"{row['max_s']:>6.2f} {row['max_rss_mb']:>7.0f} {row['failing']:>7}", flush=True)
    print(f"\ntotal: {sum(r['mutants'] for r in rows)} mutants, {sum(r['runs'] for r in rows)} "
          f"runs, {sum(r['failing'] for r in rows)} failing, {time.monotonic() - started:.0f} s")
    for row in rows:
        for f in row["failures"]:
            print(f"\n{row['format']}: {f['mutation']}\n  mutant: {f['mutant']}")
            for line in f["failed"]:
                print(f"  - {line}")
    if args.json:
        print(json.dumps(summary))
    return 1 if any(r["failing"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
