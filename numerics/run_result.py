"""The result of one run, monolithic or co-simulation: the same fields for both, so every
consumer (summary, time series, plots, studies, sweeps) reads one shape.

A long run (``STREAM_MIN_STEPS`` output steps or more) does not keep its time series in
memory: the recorders (``Recording``) hold ``CHUNK_STEPS`` steps and write each full chunk
to a ``SeriesStore`` — one preallocated file per series in a temporary folder, removed with
the result — and the result's arrays are read-only memory maps of those files.  Everything
that must not grow with the simulated time (``simulation.summary``: the statistics, the
time-series file, the plots' envelopes) reads the store chunk by chunk instead
(``SeriesStore.read``: ``os.pread``, nothing mapped), so a run's memory is its systems and
its models, whatever its length (benchmarks/README.md, "Memory").  The values are the same
bits either way: a chunk is the same elementwise arithmetic on the same numbers.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
import weakref
from dataclasses import dataclass, field

import numpy as np

STREAM_MIN_STEPS = 1 << 16      # 65 536 output steps (65 s at 1 ms; 0.5 MiB per series row): above
                                # it a recording in memory would grow past the memory of a section run
CHUNK_STEPS = 1 << 14           # steps held in memory per chunk (128 KiB per series row)


def chunk_steps() -> int:
    """CHUNK_STEPS, or ``CATENARY_COSIM_STREAM_CHUNK`` (tests: chunk edges inside a short run)."""
    v = os.environ.get("CATENARY_COSIM_STREAM_CHUNK")
    try:
        return max(int(v), 1) if v else CHUNK_STEPS
    except ValueError:
        return CHUNK_STEPS


def streaming(nt: int) -> bool:
    """Whether a run of nt output steps records to disk.  ``CATENARY_COSIM_STREAM_STEPS``
    moves the threshold (tests and benchmarks: the streamed path on a short run)."""
    v = os.environ.get("CATENARY_COSIM_STREAM_STEPS")
    try:
        limit = int(v) if v else STREAM_MIN_STEPS
    except ValueError:
        limit = STREAM_MIN_STEPS
    return nt >= max(limit, 1)


class RecordingError(OSError):
    """The series of a long run could not be written to its temporary folder (a full or
    read-only disk): one line naming the folder, the size and the cause."""


class SeriesStore:
    """Series of nt steps on disk, each ``(rows, nt)`` of one dtype in its own file (row-major:
    row j's steps contiguous), written block by block with ``os.pwrite`` and read back with
    ``os.pread`` (nothing mapped into the process, so nothing stays resident)."""

    def __init__(self, nt: int, folder: str | None = None):
        self.nt = int(nt)
        try:
            self.dir = tempfile.mkdtemp(prefix="catenary-cosim-series-", dir=folder)
        except OSError as e:
            raise RecordingError(f"a long run records its series in a temporary folder, and none could be made "
                                 f"in {folder or tempfile.gettempdir()!r} ({e.strerror or e}); set TMPDIR to a "
                                 f"writable place") from None
        self._fd_list: list[int] = []
        weakref.finalize(self, _close_and_remove, self._fd_list, self.dir)
        self.series: dict[str, tuple[int, np.dtype]] = {}
        self._fds: dict[str, int] = {}
        self.cache: dict = {}               # derived results kept with the store (filtered force)

    def add(self, name: str, rows: int, dtype=float) -> None:
        dt = np.dtype(dtype)
        path = os.path.join(self.dir, name + ".bin")
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        self._fd_list.append(fd)
        self._fds[name] = fd
        self.series[name] = (int(rows), dt)
        size = rows * self.nt * dt.itemsize
        try:
            # the whole file's blocks reserved now: a disk without room for the run's series is
            # said before the run starts, not after hours of stepping
            if size and hasattr(os, "posix_fallocate"):
                try:
                    os.posix_fallocate(fd, 0, size)
                except OSError as e:
                    if e.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                        raise
                    os.ftruncate(fd, size)
            else:
                os.ftruncate(fd, size)
        except OSError as e:
            raise self._error(f"reserving {size / 2**20:.1f} MiB for the series {name!r}", e) from None

    def _error(self, what: str, e: OSError) -> RecordingError:
        free = shutil.disk_usage(self.dir).free if os.path.isdir(self.dir) else 0
        return RecordingError(f"{what} in {self.dir!r} failed ({e.strerror or e}; {free / 2**20:.1f} MiB free "
                              f"there): a long run records its series in the temporary folder; free space or set "
                              f"TMPDIR to a disk with room")

    def write(self, name: str, n0: int, block) -> None:
        """Steps n0 .. n0 + k − 1 of every row of the series (block: (rows, k))."""
        rows, dt = self.series[name]
        if rows == 0:
            return
        b = np.asarray(block, dt).reshape(rows, -1)
        try:
            for j in range(rows):
                _pwrite_all(self._fds[name], np.ascontiguousarray(b[j]).tobytes(), (j * self.nt + n0) * dt.itemsize)
        except OSError as e:
            raise self._error(f"writing the series {name!r}", e) from None

    def write_row(self, name: str, row: int, n0: int, values) -> None:
        """Steps n0 .. n0 + k − 1 of one row."""
        _, dt = self.series[name]
        try:
            _pwrite_all(self._fds[name], np.ascontiguousarray(values, dt).tobytes(), (row * self.nt + n0) * dt.itemsize)
        except OSError as e:
            raise self._error(f"writing the series {name!r}", e) from None

    def read(self, name: str, row: int, n0: int = 0, n1: int | None = None) -> np.ndarray:
        """Steps n0 .. n1 − 1 of one row, as a new array."""
        rows, dt = self.series[name]
        n1 = self.nt if n1 is None else n1
        k = max(n1 - n0, 0)
        data = _pread_all(self._fds[name], k * dt.itemsize, (row * self.nt + n0) * dt.itemsize)
        return np.frombuffer(data, dt).copy()

    def chunks(self, n0: int = 0, n1: int | None = None, step: int | None = None):
        n1 = self.nt if n1 is None else n1
        step = step or chunk_steps()
        for a in range(n0, n1, step):
            yield a, min(a + step, n1)

    def reduce(self, name: str, row: int, fn):
        """fn over the chunks of one row (an order-independent reduction: max, an integer sum)."""
        return [fn(self.read(name, row, a, b)) for a, b in self.chunks()]

    def array(self, name: str) -> np.ndarray:
        """The series as a read-only memory map ((rows, nt); (nt,) for one row): for the
        consumers that take whole arrays (only the pages they touch are read)."""
        rows, dt = self.series[name]
        if rows * self.nt == 0:
            return np.zeros((rows, self.nt), dt)
        m = np.memmap(os.path.join(self.dir, name + ".bin"), dtype=dt, mode="r", shape=(rows, self.nt))
        return m

    def row_max(self, name: str) -> np.ndarray:
        """(rows,) the largest value of every row (exact: max does not depend on the order)."""
        rows, _ = self.series[name]
        return np.array([max(self.reduce(name, j, np.max)) for j in range(rows)]) if self.nt else np.zeros(rows)


def _close_and_remove(fds, folder):
    for fd in fds:
        try:
            os.close(fd)
        except OSError:
            pass
    shutil.rmtree(folder, ignore_errors=True)


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        view, offset = view[n:], offset + n


def _pread_all(fd: int, size: int, offset: int) -> bytes:
    parts = []
    while size > 0:
        b = os.pread(fd, size, offset)
        if not b:
            raise OSError(f"series file ended {size} bytes early")
        parts.append(b)
        size -= len(b)
        offset += len(b)
    return b"".join(parts)


class Recording:
    """A recorder's series, ``(rows, nt)`` each (``fields``: name → (rows, dtype, fill)).
    ``col(n)`` gives the column of step n in the buffers (steps are recorded in order, from 0);
    in memory the buffers are the whole series, streamed (``streaming(nt)``) they hold one
    chunk, written to the store when full (``on_flush(n0, k, buffers)`` first adds the
    recorder's derived series of that chunk).  ``finish()`` → name → the whole series
    (arrays, or read-only memory maps of the store)."""

    def __init__(self, nt: int, fields: dict, on_flush=None, stream: bool | None = None):
        self.nt = nt
        self.stream = streaming(nt) if stream is None else stream
        self.width = min(chunk_steps(), nt) if self.stream else nt
        self.fields = fields
        self.buf = {k: np.full((rows, self.width), fill, dt) for k, (rows, dt, fill) in fields.items()}
        self.n0 = 0
        self.on_flush = on_flush
        self.store = SeriesStore(nt) if self.stream else None
        if self.store is not None:
            for k, (rows, dt, _) in fields.items():
                self.store.add(k, rows, dt)

    def col(self, n: int) -> int:
        k = n - self.n0
        if k >= self.width:
            self.flush(k)
            self.n0 = n
            k = 0
        return k

    def flush(self, k: int) -> None:
        """Write the first k columns of the buffers as steps n0 .. n0 + k − 1; refill them."""
        if self.on_flush is not None:
            self.on_flush(self.n0, k, self.buf)
        for name, b in self.buf.items():
            self.store.write(name, self.n0, b[:, :k])
            b[...] = self.fields[name][2]

    def finish(self, last_n: int) -> dict:
        if not self.stream:
            return dict(self.buf)
        self.flush(last_n + 1 - self.n0)
        self.n0 = last_n + 1
        return {k: self.store.array(k) for k in self.fields}


@dataclass
class RunResult:
    mode: str                      # "monolithic" or "cosim"
    t: np.ndarray                  # (nt,) [s]
    x: np.ndarray                  # (P, nt) pantograph positions [m]
    force: np.ndarray              # (P, nt) raw contact force [N]; NaN off the line
    z_head: np.ndarray             # (P, nt) head displacement from its reference [m]
    z_wire: np.ndarray             # (P, nt) contact-wire displacement under the head [m]; NaN off the line
    uplift: np.ndarray             # (S, nt) contact-wire displacement at the interior supports [m]
    support_x: np.ndarray          # (S,) abscissae of those supports [m]
    iterations: np.ndarray         # (nt,) dropper iterations of each step (0 at t = 0)
    wall_time: float               # [s] of the time loop
    slack_count: np.ndarray | None = None          # (nt,) slack droppers (monolithic)
    coupling_iterations: np.ndarray | None = None  # (nt,) coupled evaluations per step (cosim)
    fmu_time: float | None = None  # [s] inside doStep and FMU-state save/restore (cosim)
    details: dict = field(default_factory=dict)    # mode-specific: options, system, coupling, ...
    uplift_max: np.ndarray | None = None           # (S,) largest uplift per support over the run
                                                   #   (moving-window runs; None: take it from uplift)
    force_split: np.ndarray | None = None          # (P, nt) a line with overlaps: the force on the
                                                   #   later section's wire where two run side by
                                                   #   side (0 N elsewhere; None: no overlaps)
    store: SeriesStore | None = None               # a long run: its series on disk (the arrays
                                                   #   above are memory maps of it); see the top

    @property
    def mean_iterations(self) -> float:
        return _mean_after_first(self.iterations, self.store, "iterations")

    @property
    def mean_coupling_iterations(self) -> float:
        c = self.coupling_iterations
        return _mean_after_first(c, self.store, "coupling_iterations") if c is not None else 0.0

    def max_slack_count(self) -> int:
        if self.store is not None and "slack_count" in self.store.series:
            return int(max(self.store.reduce("slack_count", 0, np.max)))
        return int(self.slack_count.max())


def _mean_after_first(a, store, name) -> float:
    """mean(a[1:]) of an integer series.  Streamed, summed chunk by chunk: a sum of integers is
    exact in any order (below 2⁵³), so the mean is np.mean's to the bit."""
    if store is None or name not in store.series:
        return float(np.mean(a[1:])) if len(a) > 1 else 0.0
    n = store.nt
    if n <= 1:
        return 0.0
    total = sum(int(np.sum(store.read(name, 0, max(a0, 1), b), dtype=np.int64)) for a0, b in store.chunks())
    return float(np.float64(total) / (n - 1))
