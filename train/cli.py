"""The training CLI: ``python -m train.ppo CONFIG [--seed N] [--out DIR] [--timesteps N] [--set k=v ...]
[--resume RUN_DIR] [--device cpu]`` (likewise ``train.sac``, ``train.recurrent_ppo``) runs :func:`main`.

A new run: the config read with the overrides (:func:`train.config.load_config`), then
:func:`train.training.train` into ``--out`` or a new run directory (:func:`train.runs.new_run_dir`). ``--resume
RUN_DIR``: :func:`train.training.resume` from the run's latest checkpoint, its config.yaml as it is (a CONFIG given
too must agree with it but for ``n_timesteps``). Bad input is one ``error:`` line and exit status 2; Ctrl-C one line
saying how to resume, exit status 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from quad_env import seeds
from train.callees import ALGORITHMS
from train.config import load_config
from train.model import check_device
from train.runs import new_run_dir, summary
from train.training import resume, set_threads, train

__all__ = ["build_parser", "main"]


def build_parser(algo: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"python -m train.{algo}",
        description=f"Train {ALGORITHMS[algo][1]} on a quad_env task from a YAML config (see train.config).",
    )
    p.add_argument("config", nargs="?", help="YAML config (optional with --resume: the run's config.yaml is used)")
    first, stop = seeds.RANGES["training"].start, seeds.RANGES["training"].stop
    p.add_argument("--seed", type=int, help=f"training seed base ({first}-{stop - 1}); overrides the config's seed")
    p.add_argument("--out", help="run directory (default: <output>/<name>-<algo>-seed<seed>-<timestamp>)")
    p.add_argument("--timesteps", type=int, help="total env steps, rounded up to whole rollouts; overrides n_timesteps")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. algo.gamma=0.98")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue RUN_DIR from its latest checkpoint")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, cuda:N, mps, auto")
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="with --resume: also load an older run's pickled files (.pkl), which runs any code they hold; only for "
        "runs from someone you trust",
    )
    return p


def main(algo: str, argv: Sequence[str] | None = None) -> int:
    """The CLI of ``train.<algo>``: 0 on success; 2 and one ``error:`` line on bad input; 130 and one line saying
    how to resume after Ctrl-C."""
    args = build_parser(algo).parse_args(argv)
    run_dir: Path | None = None
    try:
        check_device(args.device)
        if args.resume:
            if args.seed is not None or args.set or args.out:
                raise ValueError("--resume continues a run as configured; --seed, --set and --out do not apply")
            run_dir = Path(args.resume)
            saved = load_config(run_dir / "config.yaml", algo=algo)
            if args.config:
                given = load_config(args.config, algo=algo).to_dict()
                diff = [k for k, v in saved.to_dict().items() if k != "n_timesteps" and given.get(k) != v]
                if diff:
                    raise ValueError(f"CONFIG differs from the run's config.yaml in: {', '.join(diff)}")
            set_threads(saved)
            resume(run_dir, n_timesteps=args.timesteps, device=args.device, progress_bar=not args.no_progress_bar,
                   trust_pickle=args.trust_pickle)  # fmt: skip
        else:
            if not args.config:
                raise ValueError("CONFIG is required (or --resume RUN_DIR)")
            if args.trust_pickle:
                raise ValueError("--trust-pickle applies to --resume only (a new run writes no pickle)")
            overrides = list(args.set)
            if args.seed is not None:
                overrides.append(f"seed={args.seed}")
            if args.timesteps is not None:
                overrides.append(f"n_timesteps={args.timesteps}")
            config = load_config(args.config, algo=algo, overrides=overrides)
            set_threads(config)
            run_dir = Path(args.out) if args.out else new_run_dir(config)
            train(config, run_dir, device=args.device, progress_bar=not args.no_progress_bar)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if run_dir is not None and (run_dir / "config.yaml").is_file():
            resume_cmd = f"python -m train.{algo} --resume {run_dir}"
            print(f"interrupted: {resume_cmd} continues the run from its latest checkpoint", file=sys.stderr)
        else:
            print("interrupted before the run directory was created: nothing to resume", file=sys.stderr)
        return 130
    try:
        print(summary(run_dir))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
