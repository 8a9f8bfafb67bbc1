"""Result folders: written whole or not at all, and never over anything the project did not write.

A result folder (``run --out``, ``evaluate --out``, ``study --out``) is written into a new
folder beside its destination, which then takes the destination's place.  The folder carries
``.catenary-cosim-result.json``: which command wrote it and every file and folder in it (size,
SHA-256).  An existing destination is replaced only when it is

* empty, or
* a result folder of ours that nobody changed since: every entry is one the marker lists, with
  its size and content (a file added, a file edited, a link: someone else's folder).

Anything else is refused (``FolderError``) before any work, and the previous folder is removed
file by file from its marker's list, never with a recursive delete: what we did not write we
do not delete, even if it appears during the run.  The file-system root, the home folder, the
current folder and its ancestors and the project's own folder are never used as a result folder.

A sweep folder grows case by case and is resumed (``sweeps.results``): it may hold only the
sweep's own layout (``sweep_folder_state``), and nothing in it is ever removed.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import uuid
from collections.abc import Callable
from pathlib import Path

from .files import _UMASK, atomic_write

__all__ = ["MARKER", "FolderError", "folder_mode", "check_writable", "result_folder_state",
           "replace_folder", "sweep_folder_state", "mark_sweep_folder"]

MARKER = ".catenary-cosim-result.json"
_KIND_RESULT, _KIND_SWEEP = "result folder", "sweep folder"
# the project's own folder (the repository, or site-packages when installed)
_PROJECT = Path(__file__).resolve().parents[1]


class FolderError(ValueError):
    """A folder that cannot take our results; the message says why (what is in the way)."""


def folder_mode() -> int:
    """The mode a plain ``mkdir`` gives: 0777 less the umask (``mkdtemp`` gives 0700)."""
    return 0o777 & ~_UMASK


def _real(path) -> Path:
    return Path(os.path.realpath(os.path.abspath(path)))


def check_writable(path, into: bool = False) -> None:
    """A folder can be made where ``path`` goes: in the nearest existing ancestor of its parent
    (a result folder is made beside it and takes its place), or with ``into`` in ``path``
    itself when it exists (a sweep writes into its folder).  Raises FolderError."""
    p = Path(os.path.abspath(path))
    if not (into and p.is_dir()):
        p = p.parent
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise FolderError(f"{str(p)!r} is a file, so the folder cannot be made there")
    # Make and remove a folder there: permission bits do not tell (root, read-only or
    # virtual file systems such as /proc), a real attempt does.
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".catenary-cosim-check-", dir=p))
    except OSError as exc:
        raise FolderError(f"{str(p)!r} is not writable ({exc.strerror or exc})") from None


def _protected(path: Path) -> str | None:
    """Why ``path`` may never be replaced, or None."""
    real = _real(path)
    if real == Path(real.anchor):
        return "is the root of the file system"
    try:
        if real == _real(Path.home()):
            return "is the home folder"
    except RuntimeError:                      # no home folder known
        pass
    cwd = _real(os.getcwd())
    if real == cwd or real in cwd.parents:
        return "is the current folder or holds it (name a folder inside it)"
    if real == _PROJECT or real in _PROJECT.parents:
        return "holds catenary-cosim itself"
    return None


def _names(entries: list[str], limit: int = 3) -> str:
    shown = ", ".join(repr(e) for e in entries[:limit])
    return shown + (f" and {len(entries) - limit} more" if len(entries) > limit else "")


_MAX_MARKER = 64 << 20          # ours lists a few files: a marker larger than this is not ours


def _marker_bytes(folder: Path) -> bytes | None:
    """The marker's bytes: a regular file of bounded size (never a link, a device, a FIFO), or None."""
    p = Path(folder) / MARKER
    try:
        st = p.lstat()
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MAX_MARKER:
            return None
        with open(p, "rb") as fh:
            return fh.read(_MAX_MARKER + 1)
    except OSError:
        return None


def _read_marker(folder: Path) -> dict | None:
    data = _marker_bytes(folder)
    try:
        doc = json.loads(data.decode("utf-8")) if data is not None else None
    except (ValueError, RecursionError):
        return None
    return doc if isinstance(doc, dict) else None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _top_entries(folder: Path) -> list[str]:
    """The names in ``folder``, a folder's with a trailing slash."""
    with os.scandir(folder) as it:
        return sorted(e.name + ("/" if e.is_dir(follow_symlinks=False) else "") for e in it)


# ------------------------------------------------------------------ result folders
def result_folder_state(path) -> str:
    """``"absent"``, ``"empty"`` or ``"ours"`` (a result folder of ours, unchanged since it was
    written); raises FolderError saying what is in the way otherwise."""
    path = Path(path)
    why = _protected(path)
    if why:
        raise FolderError(why)
    last: Exception = FolderError("kept changing while it was read")
    for _ in range(20):
        # another writer may replace the folder while it is read (its marker then changes):
        # read it again until the marker before and after agree
        before = _marker_bytes(path)
        try:
            state = _result_state(path)
        except (FolderError, FileNotFoundError, NotADirectoryError) as e:
            if _marker_bytes(path) == before and isinstance(e, FolderError):
                raise
            last = e
            continue
        except OSError as e:                   # an unreadable folder: not one to replace
            raise FolderError(f"cannot be read ({e.strerror or e}: {e.filename})") from None
        if _marker_bytes(path) == before:
            return state
    raise last if isinstance(last, FolderError) else FolderError(f"kept changing while it was read ({last})")


def _opened(path: Path):
    """(state, real path, top entries, marker) of a folder about to be judged: state is
    "absent" or "empty" (then nothing else is needed) or None; FolderError if not a folder."""
    if not path.exists() and not path.is_symlink():
        return "absent", None, None, None
    if not path.is_dir():
        raise FolderError("exists and is not a folder")
    real = _real(path)
    top = _top_entries(real)
    if not top:
        return "empty", real, top, None
    return None, real, top, _read_marker(real)


def _result_state(path: Path) -> str:
    state, real, top, doc = _opened(path)
    if state is not None:
        return state
    if doc is None or doc.get("catenary_cosim") not in (_KIND_RESULT, _KIND_SWEEP):
        others = [n for n in top if n != MARKER]
        return _refuse(f"holds {_names(others or top)} and is not a folder catenary-cosim wrote "
                       f"(no {MARKER} of ours)")
    if doc["catenary_cosim"] == _KIND_SWEEP:
        return _refuse("holds the results of a sweep (catenary-cosim sweep), which a single result "
                       "does not replace")
    files, folders = doc.get("files"), doc.get("folders")
    if not isinstance(files, dict) or not isinstance(folders, list):
        return _refuse(f"its {MARKER} does not list the files catenary-cosim wrote")
    foreign, changed = [], []
    pending = [""]
    while pending:                            # only into the folders the marker lists
        rel = pending.pop()
        with os.scandir(real / rel if rel else real) as it:
            for e in it:
                name = f"{rel}/{e.name}" if rel else e.name
                if name == MARKER:
                    continue
                if e.is_dir(follow_symlinks=False) and name in folders:
                    pending.append(name)
                elif e.is_file(follow_symlinks=False) and name in files:
                    if not _unchanged(real / name, e.stat(follow_symlinks=False), files[name]):
                        changed.append(name)
                else:
                    foreign.append(name + ("/" if e.is_dir(follow_symlinks=False) else ""))
    if foreign:
        return _refuse(f"holds {_names(sorted(foreign))}, which {doc.get('written_by', 'catenary-cosim')} "
                       f"did not write there")
    if changed:
        return _refuse(f"{_names(sorted(changed))} changed after {doc.get('written_by', 'catenary-cosim')} "
                       f"wrote it")
    return "ours"


def _refuse(reason: str):
    raise FolderError(reason)


def _unchanged(p: Path, st: os.stat_result, rec) -> bool:
    if not isinstance(rec, dict) or st.st_size != rec.get("size"):
        return False
    if st.st_mtime_ns == rec.get("mtime_ns"):
        return True
    return _sha256(p) == rec.get("sha256")    # copied without its times: the content decides


def _write_marker(folder: Path, written_by: str) -> None:
    files, folders = {}, []
    for root, dirs, names in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for d in dirs:
            folders.append((rel / d).as_posix())
        for n in names:
            p = Path(root) / n
            st = p.lstat()
            if stat.S_ISREG(st.st_mode):
                files[(rel / n).as_posix()] = {"size": st.st_size, "mtime_ns": st.st_mtime_ns,
                                               "sha256": _sha256(p)}
    doc = {"catenary_cosim": _KIND_RESULT, "written_by": written_by,
           "files": dict(sorted(files.items())), "folders": sorted(folders)}
    (folder / MARKER).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _remove_ours(folder: Path) -> bool:
    """Remove a previous result folder file by file from its marker's list (never a recursive
    delete); True when it is gone, False when something not of ours was left in it."""
    doc = _read_marker(folder) or {}
    files = doc.get("files") if isinstance(doc.get("files"), dict) else {}
    folders = doc.get("folders") if isinstance(doc.get("folders"), list) else []
    for name in list(files) + [MARKER]:
        p = folder / name
        try:
            if p.is_file() and not p.is_symlink():
                p.unlink()
        except OSError:
            pass
    for name in sorted((f for f in folders if isinstance(f, str)), key=lambda f: -f.count("/")):
        try:
            (folder / name).rmdir()
        except OSError:
            pass
    try:
        folder.rmdir()
        return True
    except OSError:
        return False


def _retryable(exc: OSError) -> bool:
    """rename(tmp, out) failed because another writer put its folder at ``out`` meanwhile."""
    return exc.errno in (errno.EEXIST, errno.ENOTEMPTY)


def replace_folder(out, write: Callable[[Path], object], written_by: str, attempts: int = 100) -> tuple[Path, list[Path]]:
    """``write(folder)`` into a new folder beside ``out``, marked as ours, which then takes
    ``out``'s place (``out`` must be absent, empty or a result folder of ours: else
    FolderError, nothing removed).  On any failure or interruption ``out`` keeps its previous
    content and no partial folder is left.  Several writers at once: the last one wins, each
    cleans up after itself.  Returns ``(out, kept)``: ``kept`` lists previous folders that could
    not be removed because something not of ours appeared in them meanwhile (normally empty)."""
    out = Path(out)
    target = _real(out)
    result_folder_state(out)                   # before anything is written
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    kept: list[Path] = []
    away = None                                # the previous folder, moved aside, not yet superseded
    try:
        write(tmp)
        _write_marker(tmp, written_by)
        for _ in range(attempts):
            mode = folder_mode()               # a new folder: the umask's; an existing one keeps its mode
            if os.path.lexists(target):
                old = target.parent / f".{target.name}.old-{os.getpid()}-{uuid.uuid4().hex[:8]}"
                try:
                    os.rename(target, old)
                except FileNotFoundError:      # another writer moved it meanwhile
                    continue
                away = old
                # checked where it now is: no other writer touches it there (at ``out`` another
                # writer may be replacing it while it is read)
                try:
                    result_folder_state(old)
                except FolderError as e:
                    away = None
                    try:
                        os.rename(old, target)
                    except OSError:
                        raise FolderError(f"{e}; it was moved to {str(old)!r} (something else took its "
                                          f"place meanwhile)") from None
                    raise
                mode = stat.S_IMODE(os.stat(old).st_mode)
            os.chmod(tmp, mode)
            try:
                os.rename(tmp, target)
            except OSError as e:
                if not _retryable(e):
                    raise
                # another writer put its result in place meanwhile: ours supersedes it
                if away is not None and not _remove_ours(away):
                    kept.append(away)
                away = None
                continue
            if away is not None and not _remove_ours(away):
                kept.append(away)
            away = None
            return out, kept
        raise OSError(errno.EBUSY, f"other processes kept replacing {str(out)!r} ({attempts} attempts)")
    except BaseException:
        if away is not None:                   # put the previous result back where it was
            try:
                os.rename(away, target)
            except OSError:                    # another writer's result is there: it supersedes it
                _remove_ours(away)
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# ------------------------------------------------------------------ sweep folders
# what a sweep writes (sweeps.results, sweeps.plots), and atomic_write's temporary files of it
_SWEEP_TOP_FILES = {"results.csv", "results.json", MARKER}
_SWEEP_CASE_FILES = {"scenario.toml", "summary.json", "timeseries.csv", "result.json"}
_CASE_ID = re.compile(r"^[0-9a-f]{16}$")
_PLOT = re.compile(r"^[A-Za-z0-9_.-]+\.png$")


def _temporary_of(name: str, allowed: set[str]) -> bool:
    """A temporary file atomic_write left behind (a killed process) for one of ``allowed``."""
    return name.startswith(".") and name.endswith(".tmp") and any(name.startswith(f".{a}.") for a in allowed)


def sweep_folder_state(path) -> str:
    """``"absent"``, ``"empty"`` or ``"ours"`` (only what a sweep writes: results.csv/json,
    cases/<id>/…, plots/*.png); raises FolderError saying what is in the way otherwise."""
    try:
        return _sweep_state(Path(path))
    except FolderError:
        raise
    except OSError as e:                       # an unreadable folder: not one to write into
        raise FolderError(f"cannot be read ({e.strerror or e}: {e.filename})") from None


def _sweep_state(path: Path) -> str:
    state, real, top, doc = _opened(path)
    if state is not None:
        return state
    if doc is not None and doc.get("catenary_cosim") == _KIND_RESULT:
        raise FolderError(f"holds a result of {doc.get('written_by', 'catenary-cosim')}, not the results "
                          f"of a sweep")
    foreign, more = [], False
    for e in os.scandir(real):
        if len(foreign) > 3:                   # enough to say what is in the way
            more = True
            break
        if e.name in _SWEEP_TOP_FILES or _temporary_of(e.name, _SWEEP_TOP_FILES):
            if not e.is_file(follow_symlinks=False):
                foreign.append(e.name)
        elif e.name == "cases" and e.is_dir(follow_symlinks=False):
            for c in os.scandir(e.path):
                if not (_CASE_ID.match(c.name) and c.is_dir(follow_symlinks=False)):
                    foreign.append(f"cases/{c.name}")
                    continue
                for f in os.scandir(c.path):
                    if not (f.is_file(follow_symlinks=False)
                            and (f.name in _SWEEP_CASE_FILES or _temporary_of(f.name, _SWEEP_CASE_FILES))):
                        foreign.append(f"cases/{c.name}/{f.name}")
        elif e.name == "plots" and e.is_dir(follow_symlinks=False):
            foreign += [f"plots/{p.name}" for p in os.scandir(e.path)
                        if not (_PLOT.match(p.name) and p.is_file(follow_symlinks=False))]
        else:
            foreign.append(e.name + ("/" if e.is_dir(follow_symlinks=False) else ""))
    if foreign:
        names = _names(sorted(foreign)) if not more else ", ".join(repr(f) for f in sorted(foreign)[:3]) + " and more"
        raise FolderError(f"holds {names}, which a sweep does not write")
    return "ours"


def mark_sweep_folder(path) -> Path:
    """Make the sweep folder (mode of a plain mkdir) and mark it as a sweep's, once."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if _read_marker(path) is None:
        atomic_write(path / MARKER, json.dumps({"catenary_cosim": _KIND_SWEEP,
                                                "written_by": "catenary-cosim sweep"}, indent=1) + "\n")
    return path
