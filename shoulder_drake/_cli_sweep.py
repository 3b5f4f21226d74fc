"""The ``sweep`` command and ``bench sweep`` (registered by :mod:`shoulder_drake.cli`).

``shoulder-drake sweep SPEC.toml --out DIR [--scheduler tcp://host:8786 | local | serial] [--workers N]
[--max-cases N] [--json]``: the spec and the options are checked before any
work (a bad one exits 2 with one line); the run shows a bar with an ETA and
prints the Dask dashboard link when there is one; rerunning into the same
folder resumes.
"""

from __future__ import annotations

import argparse
import time

from ._cli_args import _print_json
from .errors import InputError


def cmd_sweep(args: argparse.Namespace) -> int:
    from ._outputs import check_out_dir
    from .studies.sweep import Sweep, run_sweep
    from .studies.sweep_dask import check_scheduler
    from .studies.sweep_store import require_scale

    t0 = time.perf_counter()
    if args.max_cases is not None and args.max_cases < 1:
        raise InputError(f"--max-cases must be a positive integer, given {args.max_cases}.")
    sweep = Sweep.from_toml(args.spec, max_cases=args.max_cases)  # every check of the spec, before any work
    scheduler = args.scheduler or None
    try:
        check_scheduler(scheduler, args.workers)
    except InputError as exc:
        raise InputError(str(exc).replace("n_workers", "--workers").replace("scheduler must", "--scheduler must"))
    require_scale("shoulder-drake sweep")
    out = check_out_dir(args.out, "--out")

    # The Dask dashboard link is logged by run_sweep (stderr, shown unless --quiet).
    run = run_sweep(sweep, out, scheduler=scheduler, n_workers=args.workers,
                    progress=None if not args.quiet else False)
    rep = run.to_dict()
    rep.update(name=sweep.name, shape=sweep.shape, spec_key=sweep.key, total_s=time.perf_counter() - t0)
    if args.json:
        _print_json(rep)
    elif not args.quiet:
        st = ", ".join(f"{k} {v}" for k, v in sorted(run.statuses.items())) or "none computed"
        print(f"sweep {sweep.name!r}: {run.n_cases} cases ({sweep.shape_text})")
        print(f"  computed {run.n_computed} in {run.n_groups_run} tasks, skipped {run.n_skipped} already finished; "
              f"{run.wall_s:.1f} s on {run.workers} worker(s) ({run.scheduler}), "
              f"{run.cases_per_s:.2f} cases/s; case status: {st}")
        print(f"  dataset: {out / 'parts'} (shoulder_drake.studies.load_results({str(out)!r}))")
    return 0


def add_sweep_command(command) -> argparse.ArgumentParser:
    """Register ``sweep`` with the CLI's ``command(name, help, func)`` helper."""
    p = command("sweep", "run a factorial study (poses x loads x methods x what-ifs) from a TOML spec, on Dask",
                cmd_sweep)
    p.add_argument("spec", metavar="SPEC.toml", help="the study specification (see README, Studies at scale)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="results folder: Parquet parts + sweep.json; rerun into it to resume")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="Dask scheduler address (tcp://host:8786), 'local' (default: a LocalCluster) or 'serial'")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: the machine's cores)")
    p.add_argument("--max-cases", type=int, default=None, metavar="N",
                   help="refuse specs that expand to more cases (default: the spec's max_cases, else 1000000)")
    return p


def add_bench_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bench sweep")
    g.add_argument("--spec", metavar="SPEC.toml", default=None, help="sweep spec to measure (default: 2,160 cases)")
    g.add_argument("--scaling-spec", metavar="SPEC.toml", default=None,
                   help="spec of the 1- vs 2-worker and resume runs (default: 224 cases; give the --spec for all)")
    g.add_argument("--scratch", metavar="DIR", default=None, help="folder for the benchmark's datasets (default: tmp)")


def bench_report(args: argparse.Namespace) -> dict:
    from .studies.sweep import Sweep
    from .studies.sweep_bench import bench_sweep
    from .studies.sweep_store import require_scale

    require_scale("bench sweep")
    for path in (args.spec, args.scaling_spec):
        if path:
            Sweep.from_toml(path)  # checked before any work
    return bench_sweep(spec=args.spec, out=args.scratch, scaling_spec=args.scaling_spec)


__all__ = ["cmd_sweep", "add_sweep_command", "add_bench_args", "bench_report"]
