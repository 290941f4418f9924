"""``python -m train.export``: export a trained run or a suite's classical entrant (:mod:`train.export`).

    python -m train.export runs/residual-ppo-seed100000-<stamp> --format onnx --out exports/residual
    python -m train.export --entrant pd_observer_tuned --suite v3 --format c --out exports/pd_observer_tuned
    python -m quad_env.leaderboard --model exports/residual           # score the export like the agent

Errors (a run that cannot be read or exported, a bad option) are one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from train.export.exporter import FORMATS, from_entrant, from_run, write


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.export", description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", help="a training run directory (or one of its model files)")
    parser.add_argument("--entrant", help="export this classical entrant of --suite instead of a run (its law)")
    parser.add_argument("--suite", default="v3", help="the suite of --entrant (a packaged name or a file; default v3)")
    parser.add_argument("--format", choices=FORMATS, required=True, help="onnx (onnxruntime) or c (C99 source)")
    parser.add_argument("--out", required=True, help="the export directory (created; its files are replaced)")
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="let the run's loader unpickle its files (an older run's): only for runs you trust",
    )
    parser.add_argument(
        "--no-measure",
        action="store_true",
        help="C: do not compile the source here to state its size and step time in the header",
    )
    args = parser.parse_args(argv)
    if (args.run is None) == (args.entrant is None):
        parser.error("give a run directory or --entrant NAME (one of them)")
    try:
        source = (
            from_entrant(args.entrant, args.suite)
            if args.entrant
            else from_run(args.run, trust_pickle=args.trust_pickle)
        )
        manifest = write(source, args.format, args.out, measure=not args.no_measure)
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"python -m train.export: error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    print(
        f"exported {manifest['name']!r} ({manifest['kind']}, {manifest['format']}) to {out}: "
        f"observation {manifest['obs_dim']} floats, state {manifest['state_dim']} floats"
    )
    for name in [*manifest["files"].values(), "controller.json", "policy.json"]:
        print(f"  {name}: {(out / name).stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
