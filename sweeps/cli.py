"""``catenary-cosim sweep SPEC.toml --out DIR [--scheduler ADDRESS] [--workers N]``.

Exit codes: 0 every case ok; 1 some case failed (or got no result), the count on stderr;
2 bad input (sweep file, case, option or scheduler address), one line on stderr, nothing
run; 130 / 143 interrupted by SIGINT / SIGTERM, the finished cases kept.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} workers: at least 1")
    return v


def add_parser(subparsers):
    p = subparsers.add_parser(
        "sweep", help="run a parameter sweep (grid, cases or sample) on dask.distributed",
        description="Run every case of a sweep file on an embedded LocalCluster (one worker process "
                    "per core) or an existing dask cluster; resumable: a rerun into the same --out "
                    "computes only the missing cases (docs/sweeps.md).")
    p.add_argument("spec", help="sweep file (TOML)")
    p.add_argument("--out", required=True, help="results folder (results.csv, results.json, cases/, plots/)")
    p.add_argument("--scheduler", default=None,
                   help="address of an existing dask scheduler, e.g. tcp://host:8786 (default: an embedded "
                        "LocalCluster of --workers processes)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="worker processes of the embedded LocalCluster (default: one per core; at most "
                        "one per core without --oversubscribe)")
    p.add_argument("--oversubscribe", action="store_true",
                   help="allow --workers above the number of cores (up to 8 per core, within the memory budget)")
    p.add_argument("--keep-timeseries", action="store_true", help="also write each case's timeseries.csv")
    p.add_argument("--skip-failed", action="store_true",
                   help="on a rerun, keep the recorded failures instead of running those cases again")
    p.add_argument("--no-plots", action="store_true", help="no statistic-vs-parameter plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--dry-run", action="store_true", help="check the sweep, list the cases and what is done; run nothing")
    p.set_defaults(func=command)
    return p


def _err(msg: str):
    print(msg, file=sys.stderr, flush=True)


class _WriteFailed(Exception):
    """Writing the sweep's files failed (a full disk, ...): carries the OSError."""


def _writing(fn, *args):
    try:
        return fn(*args)
    except OSError as e:
        raise _WriteFailed(e) from None


def _write_failed(out: Path, e: OSError, records: dict, sweep) -> int:
    n_ok = sum(1 for r in records.values() if r.get("status") == "ok")
    _err(f"error: writing the sweep's results to --out {str(out)!r} failed ({e.strerror or e}: "
         f"{e.filename or out}): {n_ok} of {len(sweep.cases)} cases finished and kept; rerun the same "
         f"command to compute the others")
    return 1


def _check_options(args) -> str | None:
    """The one line for an option that is not allowed (checked before the sweep file), or None."""
    from .engine import check_scheduler_address
    from .run_case import work_limits
    if args.scheduler is not None:
        allowed = check_scheduler_address(args.scheduler)
        if allowed:
            return f"error: option '--scheduler' = {args.scheduler!r} is not allowed: {allowed}"
    if args.workers is not None and not args.scheduler:
        allowed = work_limits().check_workers(args.workers, args.oversubscribe)
        if allowed:
            return f"error: option '--workers' = {args.workers} is not allowed: {allowed}"
    return None


def command(args) -> int:
    """Options first (one line, exit 2), then the sweep.  SIGINT / SIGTERM are handled from the
    start: one that arrives while the sweep file and its cases are being checked ends here."""
    from .engine import Interrupted, install_signal_handlers, said
    bad = _check_options(args)
    if bad:
        _err(bad)
        return 2
    restore = install_signal_handlers()
    _PHASE["ran"] = False
    try:
        return _command(args)
    except Interrupted as e:            # outside the run itself: the checks, or the final tables
        said()
        name = signal.Signals(e.signum).name
        if _PHASE["ran"]:
            _err(f"interrupted by {name} after the cases ran: they are kept in {args.out}; rerun the same "
                 f"command to write results.csv, results.json and the plots")
        else:
            _err(f"interrupted by {name} before any case ran: nothing was written")
        return 128 + e.signum
    finally:
        restore()


_PHASE = {"ran": False}                 # past the start of the run (for an interrupt's one line)


def _command(args) -> int:
    from . import results, spec
    from .engine import Engine, Interrupted, deferred_signals, hard_exit, install_signal_handlers, said
    try:
        sweep = spec.load_sweep(args.spec)
    except spec.SweepError as e:
        _err(f"error: {e}")
        return 2
    if args.scheduler and args.workers:
        _err("error: --workers sizes the embedded LocalCluster; with --scheduler the cluster has its own workers")
        return 2
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        _err(f"error: --out {out} exists and is not a folder")
        return 2
    from numerics import folders
    try:                                   # resumable: only a sweep's own files may be there
        folders.sweep_folder_state(out)
        folders.check_writable(out, into=True)
    except folders.FolderError as e:
        _err(f"error: --out {str(out)!r}: {e}; nothing was changed (allowed: a new folder, an empty one, "
             f"or the results folder of a sweep, to resume)")
        return 2
    damaged: list = []                     # (file, what is wrong): those cases run again
    done = results.finished(out, sweep.cases, args.keep_timeseries, retry_failed=not args.skip_failed,
                            damaged=damaged)
    for file, why in damaged[:10]:
        _err(f"warning: {file} is damaged ({why}): that case runs again")
    if len(damaged) > 10:
        _err(f"warning: {len(damaged) - 10} more damaged case files: those cases run again")
    invalid = [c for c in sweep.cases if c.invalid and c.id not in done]
    to_run = [c for c in sweep.cases if c.id not in done and not c.invalid]
    dup = f", {sweep.duplicates} duplicate(s) merged" if sweep.duplicates else ""
    if args.dry_run:
        for c in sweep.cases:
            rec = None if c.id in done or c.invalid else results.read_record(out, c.id)
            state = ("done" if c.id in done else "invalid" if c.invalid else
                     "failed, to run again" if rec and rec.get("status") == "failed" else "to run")
            print(f"{c.id}  {state:<20} {c.source}")
        print(f"{len(sweep.cases)} cases{dup}: {len(done)} done, {len(to_run)} to run, {len(invalid)} refused by the checks")
        return 0
    records = dict(done)
    counts: dict = {"ok": 0, "failed": 0}
    bar = None
    engine = Engine(args.scheduler, args.workers)
    restore = install_signal_handlers()
    _PHASE["ran"] = True
    info, lost, t0 = {}, [], time.perf_counter()
    try:
        if to_run:
            engine.start(len(to_run))      # a bad --scheduler fails here, before anything is written
        _writing(folders.mark_sweep_folder, out)
        for c in invalid:                  # on_invalid = "record": refused by the scenario checks
            rec = results.make_record(c, "failed", f"refused by the scenario checks: {c.invalid}")
            _writing(results.write_case, out, c, rec)
            records[c.id] = rec
        n_w = engine.n_workers() if to_run else 0
        where = (f" on {args.scheduler} ({n_w} workers)" if args.scheduler else
                 f" on a LocalCluster of {n_w} worker processes") if to_run else ""
        _err(f"sweep {sweep.path.name}: {len(sweep.cases)} cases{dup} ({sweep.mode}), {len(done)} already done, "
             f"{len(to_run)} to run{where}")
        if to_run:
            from tqdm import tqdm
            bar = tqdm(total=len(to_run), desc="sweep", unit="case", file=sys.stderr, dynamic_ncols=True,
                       disable=args.no_progress, mininterval=0.5,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} [{elapsed}<{remaining}, "
                                  "{rate_fmt}]{postfix}")

            def show(running=None):
                if running is not None:
                    counts["running"] = running
                if bar is not None:
                    r = counts.get("running", "?")
                    bar.set_postfix_str(f"ok {counts['ok']} failed {counts['failed']} running {r}", refresh=True)

            def on_result(case, o):
                ok = o["status"] == "ok"
                rec = results.make_record(case, o["status"], o.get("message", ""), o.get("wall_time_s"),
                                          o.get("summary") if ok else None, o.get("worker", ""),
                                          o.get("en50318") if ok else None)
                _writing(results.write_case, out, case, {k: v for k, v in rec.items() if k != "summary"},
                         o.get("columns") if ok else None, o.get("summary") if ok else None)
                records[case.id] = rec
                counts["ok" if ok else "failed"] += 1
                now = time.monotonic()
                if now - counts.get("tables_at", now) > 30.0:   # results.csv current on long sweeps
                    _writing(results.write_tables, out, sweep, records)
                    counts["tables_at"] = now
                counts.setdefault("tables_at", now)
                if bar is not None:
                    bar.update(1)
                show()

            show(0)
            lost = engine.run(to_run, sweep.mode, args.keep_timeseries, on_result, progress=show)
            info = engine.worker_info()
    except Interrupted as e:
        with deferred_signals():
            if bar is not None:
                bar.close()
                bar = None
            clean = engine.abort()         # bounded: the workers are stopped, not waited for
            if out.is_dir():
                results.write_tables(out, sweep, records)
            n_ok = sum(1 for r in records.values() if r.get("status") == "ok")
            name = signal.Signals(e.signum).name
            _err(f"interrupted by {name}: {n_ok} of {len(sweep.cases)} cases finished and kept in {out}; "
                 f"rerun the same command to compute the other {len(sweep.cases) - n_ok}")
            said()
        if not clean:                      # dask's exit-time handlers would wait for what did not close
            hard_exit(128 + e.signum)
        return 128 + e.signum
    except ConnectionError as e:
        _err(f"error: {e}")
        return 2
    except _WriteFailed as e:              # writing a case's files (a full disk, ...): one line
        return _write_failed(out, e.args[0], records, sweep)
    finally:
        if bar is not None:
            bar.close()
        engine.close()
        restore()
    wall = time.perf_counter() - t0
    extra = {"run": {"computed": len(to_run) - len(lost), "reused": len(done), "wall_time_s": wall,
                     "cases_per_minute": 60.0 * (len(to_run) - len(lost)) / wall if to_run and wall > 0 else None,
                     "scheduler": args.scheduler or "LocalCluster",
                     "workers": {k: v for k, v in info.items()} if info else {}}}
    try:
        results.write_tables(out, sweep, records, extra)
    except OSError as e:
        return _write_failed(out, e, records, sweep)
    if not args.no_plots:
        try:
            from . import plots
            plots.plot_sweep(out, sweep, records)
        except Exception as e:             # a plot must not lose the results
            _err(f"warning: plots not written: {type(e).__name__}: {e}")
    try:                                   # a [sample] block: its distribution (sweeps.distribution)
        from .distribution import write_distribution
        write_distribution(out, sweep, records, plots=not args.no_plots)
    except OSError as e:
        return _write_failed(out, e, records, sweep)
    except Exception as e:                 # (a plot) must not lose the results
        _err(f"warning: distribution not written: {type(e).__name__}: {e}")
    n_failed = sum(1 for c in sweep.cases if records.get(c.id, {}).get("status") == "failed")
    n_ok = sum(1 for c in sweep.cases if records.get(c.id, {}).get("status") == "ok")
    msg = f"{n_ok} of {len(sweep.cases)} cases ok"
    if n_failed:
        msg += f", {n_failed} failed (status and message in {out / 'results.csv'})"
    n_unverified = results.not_within_bounds(records)
    if n_unverified:
        msg += (f", {n_unverified} of them not within the verified discretisation bounds (column "
                f"within_verified_bounds; summary.json \"discretisation\")")
    if lost:
        msg += f", {len(lost)} got no result (the cluster went away): rerun to compute them"
    _err(msg + f"; results in {out}")
    return 1 if n_failed or lost else 0
