"""``sdfric sweep SPEC.yaml``: a robust-stability or basin study on Dask, written to Zarr (resumable).

Exit 0 when every block is written; 2 on a bad spec or output (one line); 130 when interrupted -- the
blocks finished so far stay in the store, and the same command resumes.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from sdfric_ros.cli.common import int_in
from sdfric_ros.core.errors import UsageError
from sdfric_ros.core.progress import Progress

__all__ = ["register"]


def run_sweep_command(args: argparse.Namespace) -> int:
    from sdfric_ros.sweep import require_dependencies
    from sdfric_ros.sweep.blocks import plan_blocks
    from sdfric_ros.sweep.engine import run_in_process, run_sweep
    from sdfric_ros.sweep.spec import load_spec
    if args.scheduler and args.workers:
        raise UsageError("--workers sizes the embedded LocalCluster: not allowed with --scheduler "
                         "(the cluster's workers are started there)")
    if args.in_process and args.scheduler:
        raise UsageError("--in-process and --scheduler exclude each other")
    spec = load_spec(args.spec)
    require_dependencies()
    out = args.out or os.path.splitext(os.path.basename(args.spec))[0] + ".zarr"
    plan = plan_blocks(spec)
    cells = math.prod(spec.shape)
    print(f"sweep {args.spec}: {' x '.join(f'{a.name}[{len(a.values)}]' for a in spec.axes)} = {cells} cells "
          f"x {spec.draws} draws x {spec.duration:g} s; {plan.n_blocks} blocks of {' x '.join(map(str, plan.chunks))}"
          f" cells -> {out}", flush=True)
    with Progress("sweep") as bar:
        try:
            if args.in_process:
                report = run_in_process(spec, out, progress=bar)
            else:
                report = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers, progress=bar)
        except KeyboardInterrupt:
            bar.close()
            print(f"sdfric: error: interrupted: the finished blocks are kept in {out}; run the same command to "
                  "resume", file=sys.stderr, flush=True)
            return 130
    if not report.computed:
        print(f"nothing to compute: all {report.blocks} blocks of {out} were finished before")
        return 0
    where = "in this process" if args.in_process else f"on {report.workers} Dask worker(s)"
    print(f"wrote {out}: {report.computed} blocks computed {where} in {report.seconds:.2f} s, "
          f"{report.skipped} finished before (resumed)" if report.skipped else
          f"wrote {out}: {report.computed} blocks computed {where} in {report.seconds:.2f} s")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="robust-stability / basin sweeps on Dask (LocalCluster or a scheduler), "
                                     "written to Zarr; a rerun resumes")
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec (README, 'Sweeps'; config/sweep_*.yaml)")
    p.add_argument("--out", metavar="DIR.zarr", help="the Zarr store (default: SPEC's name + .zarr)")
    p.add_argument("--scheduler", metavar="ADDRESS|FILE",
                   help="an existing Dask scheduler: tcp://host:8786 or a scheduler file (default: a LocalCluster)")
    p.add_argument("--workers", type=int_in("workers", 1, 1024),
                   help="LocalCluster worker processes (default: the cores)")
    p.add_argument("--in-process", action="store_true",
                   help="no Dask: every block in this process (the reference; for debugging)")
    p.set_defaults(func=run_sweep_command)
