"""The dask.distributed engine of a sweep.

Without a scheduler address: an embedded ``LocalCluster`` — one single-threaded worker process
per core, on 127.0.0.1, no dashboard.  With one (``tcp://host:8786``): a ``Client`` of that
existing cluster.  Each case is one task (``run_task``) that runs the case in the worker's own
process through ``sweeps.run_case`` (which keeps the FMUs per catenary design in the worker);
a case's failure comes back as a result, a worker that dies mid-case is dask's business
(``distributed.scheduler.allowed-failures`` retries on another worker, then ``KilledWorker``).
The client hands every result to ``on_result`` the moment it arrives.
"""
from __future__ import annotations

import logging
import os
import signal
import sys
import time
import uuid


_AGAIN = object()


class Interrupted(BaseException):
    """SIGINT / SIGTERM during a sweep (BaseException: no `except Exception` swallows it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def run_task(data: dict, source: str, mode: str, keep_timeseries: bool) -> dict:
    """One case, in a worker.  Never raises for a case's own failure: returns the message."""
    t0 = time.perf_counter()
    try:
        from distributed import get_worker
        worker = get_worker().address
    except Exception:
        worker = f"pid {os.getpid()}"
    try:
        from sweeps import run_case
        r = run_case.run_case(data, source, mode, keep_timeseries=keep_timeseries)
        return {"status": "ok", "summary": r["summary"], "columns": r["columns"],
                "wall_time_s": r["wall_time_s"], "worker": worker,
                "en50318": run_case.validation(r["summary"], r["speed_class_kmh"])}
    except Exception as e:          # non-convergence, FMU error, refused by the checks, ...
        msg = f"{type(e).__name__}: {e}".strip()
        return {"status": "failed", "message": msg, "wall_time_s": time.perf_counter() - t0,
                "worker": worker}


def worker_info() -> dict:
    """Memory and cache state of the worker process this runs in."""
    import psutil
    from sweeps import run_case
    info = run_case.cache_info()
    info["rss_mb"] = psutil.Process().memory_info().rss / 2**20
    return info


ABORT_GRACE_S = 5.0     # an interrupt: how long the cluster and the client may take to close
HARD_EXIT_S = 12.0      # an interrupt: the process ends this long after the signal, whatever still runs


def check_scheduler_address(address: str) -> str | None:
    """None if ``address`` is a dask scheduler address this client can dial (scheme, host and
    port well formed; whether something listens there is found out on connecting), else what
    is allowed — so that ``--scheduler garbage://::`` is one line before any work."""
    allowed = "a dask scheduler address such as tcp://host:8786 (schemes: {})"
    try:
        from distributed.comm import parse_address, registry
        from distributed.comm.addressing import parse_host_port
    except ImportError:
        return None                 # the engine's own ConnectionError says what to install
    schemes = sorted(registry.backends)
    if not isinstance(address, str) or not address.strip():
        return allowed.format(", ".join(schemes))
    try:
        scheme, loc = parse_address(address, strict=False)      # host:port alone is tcp, as for dask
        registry.get_backend(scheme)
        if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
            host, port = parse_host_port(loc)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("no host or port")
        elif scheme != "inproc" and not loc:
            raise ValueError("no location")
    except (ValueError, TypeError):
        return allowed.format(", ".join(schemes))
    return None


def _descendants() -> list:
    """This process's child processes (the LocalCluster's worker processes), recursively,
    without multiprocessing's resource tracker (it exits with this process, and killing it
    makes the workers print tracebacks)."""
    import psutil
    out = []
    for p in psutil.Process().children(recursive=True):
        try:
            if "resource_tracker" not in " ".join(p.cmdline()):
                out.append(p)
        except psutil.Error:
            pass
    return out


def _stop_processes(procs, wait: float = 2.0):
    """SIGTERM, then SIGKILL after ``wait`` s for those still there."""
    import psutil
    for p in procs:
        try:
            p.terminate()
        except psutil.Error:
            pass
    _, alive = psutil.wait_procs(procs, timeout=wait)
    for p in alive:
        try:
            p.kill()
        except psutil.Error:
            pass
    psutil.wait_procs(alive, timeout=wait)


class Engine:
    def __init__(self, scheduler: str | None = None, workers: int | None = None, quiet: bool = True):
        self.scheduler, self.workers, self.quiet = scheduler, workers, quiet
        self.client = self.cluster = None
        self._partial: list = []        # clients / clusters of a start that was interrupted

    def start(self, n_cases: int):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as e:
            raise ConnectionError(f"the sweep engine needs dask.distributed ({e}): "
                                  "pip install 'catenary-cosim[sweep]'") from None
        if self.quiet:             # after the import: distributed sets its levels when imported
            for name in ("distributed", "distributed.nanny", "distributed.worker", "distributed.scheduler",
                         "distributed.client", "distributed.core", "distributed.comm", "tornado", "asyncio"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
        from distributed.deploy.spec import SpecCluster
        before = set(Client._instances) | set(SpecCluster._instances)
        try:
            if self.scheduler:
                try:
                    self.client = Client(self.scheduler, timeout="10s")
                except (OSError, TimeoutError, ValueError) as e:
                    raise ConnectionError(f"no dask scheduler at {self.scheduler}: {e}") from None
                return self
            from sweeps import run_case
            n = self.workers or min(run_case.work_limits().machine_cores(), max(n_cases, 1))
            # The workers ignore SIGINT (an ignored signal stays ignored in the spawned processes;
            # a blocked one does not: multiprocessing's spawn clears the mask): a Ctrl-C reaches
            # the whole process group, but only this process decides what stops.  So a Ctrl-C
            # during the start (seconds) is lost; SIGTERM interrupts the start at once.
            old = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                            silence_logs=logging.CRITICAL if self.quiet else logging.WARNING)
                self.client = Client(self.cluster)
            finally:
                signal.signal(signal.SIGINT, old)
        except BaseException:           # an interrupt mid-start: what was made is closed by abort()
            self._partial = [o for o in set(Client._instances) | set(SpecCluster._instances)
                             if o not in before and o is not self.client and o is not self.cluster]
            raise
        return self

    def abort(self, grace: float = ABORT_GRACE_S) -> bool:
        """Stop at once (an interrupt): the cluster and the client are closed in helper threads
        while the worker processes are terminated (their running cases are abandoned: a rerun
        computes them), so no close waits for a case to finish.  Bounded: ≈ ``grace`` + 3 s at
        most.  True if everything closed (else the caller ends the process with ``os._exit``:
        dask's exit-time handlers would wait again for what did not close)."""
        import threading
        objs = [o for o in (self.cluster, self.client) if o is not None] + self._partial
        self.client = self.cluster = None
        self._partial = []

        def close(o):
            try:
                o.close(timeout=grace)
            except BaseException:
                pass
        threads = [threading.Thread(target=close, args=(o,), name="sweep-abort", daemon=True) for o in objs]
        for t in threads:               # the cluster first: its nannies close, so they restart no worker
            t.start()
        deadline = time.monotonic() + grace + 0.5
        if self.scheduler is None:
            time.sleep(0.3)
            _stop_processes(_descendants())
        for t in threads:
            t.join(max(deadline - time.monotonic(), 0.0))
        if self.scheduler is None and _descendants():   # started meanwhile (an interrupted start)
            _stop_processes(_descendants(), wait=1.0)
        return all(str(getattr(o, "status", "closed")).split(".")[-1] == "closed" for o in objs) \
            and not (self.scheduler is None and _descendants())

    def close(self):
        for obj in (self.client, self.cluster):
            if obj is None:
                continue
            try:
                obj.close(timeout=10) if obj is self.client else obj.close(timeout=20)
            except BaseException:
                pass
        self.client = self.cluster = None

    def n_workers(self) -> int:
        try:
            return len(self.client.scheduler_info().get("workers", {}))
        except Exception:
            return 0

    def worker_info(self) -> dict:
        try:
            return self.client.run(worker_info)
        except Exception:
            return {}

    def run(self, cases, mode: str, keep_timeseries: bool, on_result, progress=None) -> list:
        """Submit every case, hand each outcome to ``on_result(case, outcome)`` as it arrives;
        returns the cases that got no outcome (the cluster went away)."""
        from distributed import as_completed
        token = uuid.uuid4().hex[:8]
        futs = {}
        for c in cases:
            f = self.client.submit(run_task, c.data, c.source, mode, keep_timeseries,
                                   key=f"sweep-case-{c.id}-{token}", pure=False)
            futs[f] = c
        keys = {f.key for f in futs}
        ac = as_completed(list(futs))
        pending = set(futs)
        lost = []
        last_poll = 0.0
        try:
            while pending:
                batch = ac.next_batch(block=False) if ac.has_ready() else []
                for f in batch:
                    out = self._outcome(f)
                    if out is _AGAIN:                # its result was on a worker that died
                        ac.add(f)                    # before we fetched it: dask recomputes it
                        continue
                    pending.discard(f)
                    case = futs.pop(f)
                    f.release()
                    if out is None:
                        lost.append(case)
                    else:
                        with deferred_signals():     # a case's files are written whole
                            on_result(case, out)
                now = time.monotonic()
                if progress is not None and (batch or now - last_poll > 1.0):
                    last_poll = now
                    try:
                        nthreads = self.client.nthreads()
                        running = sum(min(nthreads.get(w, 1), sum(1 for k in ks if k in keys))
                                      for w, ks in self.client.processing().items())
                    except Exception:
                        running = None
                    progress(running)
                if not batch:
                    if self.client.status in ("closed", "closing"):
                        lost += [futs.pop(f) for f in list(pending)]
                        break
                    time.sleep(0.05)
        except Interrupted:
            raise                       # abort() closes the client: the scheduler forgets its tasks
        except BaseException:
            self._cancel(futs)
            raise
        self._cancel(futs)
        return lost

    def _cancel(self, futs):
        if futs:
            try:
                self.client.cancel(list(futs), force=True)
            except Exception:
                pass

    @staticmethod
    def _outcome(f):
        """The case's outcome dict; None: cancelled (no result, a rerun computes it);
        _AGAIN: not done any more (its result was lost with a worker and is being recomputed)."""
        if f.status == "finished":
            try:
                return f.result(timeout=120)
            except Exception as e:
                if f.status not in ("finished", "error", "cancelled"):
                    return _AGAIN
                if f.status == "cancelled":
                    return None
                return {"status": "failed", "message": f"result lost: {type(e).__name__}: {e}", "worker": ""}
        if f.status not in ("error", "cancelled"):
            return _AGAIN
        if f.status == "error":
            e = f.exception()
            name = type(e).__name__
            if name == "KilledWorker":
                msg = (f"the worker running this case died and dask's retries "
                       f"(distributed.scheduler.allowed-failures) are used up: {e}")
            else:
                msg = f"{name}: {e}"
            return {"status": "failed", "message": msg, "worker": ""}
        return None                         # cancelled / lost: not a result, rerun computes it


_SIG = {"defer": 0, "pending": None, "said": False}


class deferred_signals:
    """Hold an Interrupted back until the block is done."""

    def __enter__(self):
        _SIG["defer"] += 1

    def __exit__(self, *exc):
        _SIG["defer"] -= 1
        if not _SIG["defer"] and _SIG["pending"] is not None and exc[0] is None:
            signum, _SIG["pending"] = _SIG["pending"], None
            raise Interrupted(signum)


def _watchdog(signum: int, after: float):
    """The hard bound on an interrupt: ``after`` s after the signal, whatever is still running
    (a close that hangs, dask's exit-time handlers), the worker processes are killed and the
    process ends with 128 + signum, with the one line if it was not written yet."""
    time.sleep(after)
    try:
        import psutil
        for p in _descendants():
            try:
                p.kill()
            except psutil.Error:
                pass
        if not _SIG["said"]:
            eprint(f"interrupted by {signal.Signals(signum).name}: stopped after {after:g} s; the finished "
                   f"cases are kept; rerun the same command to compute the others")
    finally:
        hard_exit(128 + signum)


def hard_exit(code: int):
    """End the process now (os._exit: no exit-time handler waits for a cluster that did not
    close), after flushing stderr and unlinking the semaphores of the multiprocessing queues
    (their finalizers: else the resource tracker warns about each on stderr)."""
    try:
        sys.stderr.flush()
        sys.stdout.flush()
        import multiprocessing.util
        multiprocessing.util._run_finalizers(0)
    except BaseException:
        pass
    os._exit(code)


def said():
    """The interrupt's one line has been written (the watchdog will not write its own)."""
    _SIG["said"] = True


def install_signal_handlers(hard_exit_s: float = HARD_EXIT_S):
    """SIGINT / SIGTERM raise Interrupted in the main thread (once; a second one exits now), and
    start the watchdog that ends the process ``hard_exit_s`` s later at the latest."""
    import threading

    def handler(signum, frame):
        signal.signal(signal.SIGINT, lambda *a: os._exit(128 + signal.SIGINT))
        signal.signal(signal.SIGTERM, lambda *a: os._exit(128 + signal.SIGTERM))
        threading.Thread(target=_watchdog, args=(signum, hard_exit_s), name="sweep-watchdog",
                         daemon=True).start()
        if _SIG["defer"]:
            _SIG["pending"] = signum
            return
        raise Interrupted(signum)
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    return lambda: [signal.signal(s, h) for s, h in old.items()]


def eprint(*a):
    print(*a, file=sys.stderr, flush=True)


class study_executor:
    """A ``concurrent.futures`` executor on the same engine as the sweeps — an embedded
    LocalCluster of single-threaded worker processes, or an existing cluster by address — for
    callers written against ``ProcessPoolExecutor`` (the paper's studies:
    ``with study_executor(workers) as ex:`` in place of ``ProcessPoolExecutor(max_workers=workers)``;
    ``concurrent.futures.as_completed`` works on its futures)."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        self.engine = Engine(scheduler, workers)
        self.workers = workers

    def __enter__(self):
        self.engine.start(self.workers or (os.cpu_count() or 1))
        return self.engine.client.get_executor(pure=False)

    def __exit__(self, *exc):
        self.engine.close()
