"""The FMUs of a catenary design, built on first use and cached.

The cache key is the hash of everything a binary is made from (the C sources, this
builder's Python files) plus the exported system, so a changed source or design rebuilds.
``CATENARY_COSIM_CACHE`` moves the cache (default ``~/.cache/catenary-cosim``).

Every entry is verified before it is used, and rebuilt (one line on stderr) when it does not
match: a build folder and an unzipped FMU (``<name>.unzipped/``) hold a ``manifest.json``
with the size and SHA-256 of each of their files, written last, inside a temporary folder
that is then renamed into place — so a half-done build is never found, and a truncated
``.fmu``, a garbled or missing binary or resource is rebuilt before fmpy reads the zip or
loads the binary.  The small indexes (``designs/``, ``lines/``) carry a checksum
(numerics.files.write_checked).  A file is hashed once per process while it is unchanged
(its size, times and inode), so a warm run hashes ≈ 1.5 MB once (≈ 3 ms).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from numerics.defaults import cache_folder, report_damaged
from numerics.files import DamagedFile, atomic_write, read_checked, write_checked

from .build import FMU_SRC, BuildError, build_fmu, model_spec
from .resource import system_text

if TYPE_CHECKING:
    from catenary_model.discretise import CatenarySystem
    from catenary_model.options import SolverOptions

HERE = Path(__file__).resolve().parent
MANIFEST = "manifest.json"           # in a build folder and an unzipped FMU: every file's size and SHA-256
FMU_PAIR = ("catenary.fmu", "pantograph.fmu")
_ABSENT = "absent"                   # _damage: nothing there yet (not a damage: nothing to report)
_HASHES: dict = {}                   # path -> (stat identity, size, SHA-256): hashed once while unchanged


def _file_record(path: Path) -> tuple[int, str]:
    """(size, SHA-256 hex) of a file, from _HASHES while its size, times and inode are those it
    had when it was hashed (every write changes its ctime)."""
    st = os.stat(path)
    ident = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    hit = _HASHES.get(str(path))
    if hit is not None and hit[0] == ident:
        return hit[1], hit[2]
    h, n = hashlib.sha256(), 0
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
            n += len(chunk)
    _HASHES[str(path)] = (ident, n, h.hexdigest())
    return n, h.hexdigest()


def _write_manifest(folder: Path, source: dict | None = None) -> None:
    """``folder/manifest.json``: the size and SHA-256 of every file in ``folder`` (and ``source``:
    what the folder was made from), written last and whole."""
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            files[p.relative_to(folder).as_posix()] = list(_file_record(p))
    atomic_write(folder / MANIFEST, json.dumps({"format": 1, "files": files, "source": source}, indent=1))


def _damage(folder: Path, required: tuple[str, ...], source: dict | None = None) -> str | None:
    """None when ``folder`` holds ``required`` and every file its manifest lists, each of the
    size and SHA-256 listed (and was made from ``source``); _ABSENT when there is no folder;
    otherwise what is wrong, in a few words."""
    if not folder.is_dir():
        return _ABSENT
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = manifest["files"]
        listed = {str(k): (int(v[0]), str(v[1])) for k, v in files.items()}
    except FileNotFoundError:
        return "it has no manifest: a build that did not finish"
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        return "its manifest is unreadable"
    for name in required:
        if name not in listed:
            return f"its manifest does not list {name}"
    if source is not None and manifest.get("source") != source:
        return f"it was made from another {source.get('name', 'file')}"
    for name, (size, sha) in listed.items():
        p = folder / name
        try:
            actual = p.stat().st_size
        except FileNotFoundError:
            return f"{name} is missing"
        except OSError as e:
            return f"{name} cannot be read: {e.strerror}"
        if actual != size:
            return f"{name}: {actual} bytes where the manifest says {size}"
    for name, (size, sha) in listed.items():
        try:
            if _file_record(folder / name) != (size, sha):
                return f"{name}: its SHA-256 differs from the manifest's"
        except OSError as e:
            return f"{name} cannot be read: {e.strerror}"
    return None


def _discard(folder: Path) -> None:
    """Remove a damaged entry: renamed aside first (a concurrent reader finds it gone, not half
    removed), then deleted."""
    trash = folder.with_name(f".damaged-{folder.name}-{uuid.uuid4().hex[:8]}")
    try:
        folder.rename(trash)
    except FileNotFoundError:
        return                              # another process discarded it already
    except OSError:
        trash = folder
    shutil.rmtree(trash, ignore_errors=True)


def _source_digest() -> str:
    """Hash of everything an FMU binary is made from (C sources, variable tables, builder)."""
    h = hashlib.sha256()
    files = sorted(p for p in FMU_SRC.rglob("*") if p.is_file() and p.suffix in (".c", ".h"))
    files += sorted(HERE.glob("*.py"))
    for p in files:
        h.update(p.as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def catenary_spec(options: "SolverOptions"):
    """The catenary FMU's spec with this design's internal step as its DefaultExperiment
    stepSize: an importer that runs the FMU at its own default (fmusim, a libcosim script) then
    steps in whole internal steps, which the FMU with a moving-load kernel requires (a fixed
    1 ms there was refused at the first doStep of a 2 ms design)."""
    import dataclasses
    spec = model_spec("catenary")
    return dataclasses.replace(spec, default_experiment={**spec.default_experiment, "stepSize": float(options.h)})


def build_fmus(system: "CatenarySystem", options: "SolverOptions", out_dir, fmi_version: int = 2,
               sanitize: bool = False, platforms=None) -> tuple[Path, Path]:
    """Build ``catenary.fmu`` (this catenary design as its resource) and ``pantograph.fmu``
    into ``out_dir``; returns their paths.  ``platforms``: the binaries to put in (None = the
    host, "all", or a list of names; fmu_builder/platforms.py)."""
    out_dir = Path(out_dir)
    res = {"catenary_system.txt": system_text(system, options).encode("ascii")}
    cat = build_fmu(catenary_spec(options), out_dir, fmi_version, resources=res, sanitize=sanitize,
                    file_name="catenary.fmu", platforms=platforms)
    pan = build_fmu("pantograph", out_dir, fmi_version, sanitize=sanitize, file_name="pantograph.fmu",
                    platforms=platforms)
    return cat, pan


def first_use(what: str, root: Path) -> None:
    """One line on stderr before a first-use build, terminal or not (a cold run was silent for
    ≈ 28 s: 17 s compiling, 10 s the moving-load kernel, measured on a shared 2-core machine)."""
    import sys
    print(f"catenary-cosim: {what} (first use; typically 5–40 s, cached in {root})", file=sys.stderr, flush=True)


def _cached_build(root: Path, name: str, files: tuple[str, ...], build, what: str = "FMU build",
                  source: dict | None = None, notice: str | None = None) -> Path:
    """``root/name`` holding ``files``: found and verified against its manifest, or made by
    ``build(folder)`` in a temporary folder whose manifest is written last and that is then
    renamed into place (atomic: a concurrent builder either wins or finds it).  A damaged entry
    is reported on stderr, removed and built again — never used.  ``notice``: what a first
    build does, said on stderr (first_use) before it starts."""
    d = root / name
    reason = _damage(d, files, source)
    if reason is None:
        return d
    if reason != _ABSENT:
        report_damaged(what, d, reason)
        _discard(d)
    elif notice:
        first_use(notice, root)
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="build-", dir=root))
    try:
        build(tmp)
        _write_manifest(tmp, source)
        try:
            tmp.rename(d)
        except OSError:                     # a concurrent builder's entry is there
            if _damage(d, files, source) is not None:
                _discard(d)                 # (a damaged one that builder had not removed yet)
                tmp.rename(d)
            else:
                shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return d


def cached_fmus(system: "CatenarySystem", options: "SolverOptions", fmi_version: int = 2,
                cache_root=None, notice: bool = True) -> tuple[Path, Path]:
    """The FMUs for this system, built on first use and rebuilt whenever the C sources, the
    variable tables or the catenary design (its exported system) change.  ``notice``: say on
    stderr that a first build compiles (False where the caller has said so already)."""
    root = cache_folder(cache_root)
    key = hashlib.sha256((_source_digest() + system_text(system, options)).encode()).hexdigest()[:20]
    d = _cached_build(root, f"fmi{fmi_version}-{key}", FMU_PAIR,
                      lambda tmp: build_fmus(system, options, tmp, fmi_version),
                      notice=f"compiling catenary.fmu and pantograph.fmu (FMI {fmi_version}) for this catenary "
                             "design" if notice else None)
    return d / "catenary.fmu", d / "pantograph.fmu"


def _indexed_fmus(root: Path, index: Path, build) -> tuple[Path, Path, dict]:
    """(catenary.fmu, pantograph.fmu, meta) found through the small JSON ``index`` (meta's
    "folder" names the build under ``root``; the index carries a checksum, the build its
    manifest), or ``build()`` -> meta, written to the index and returned.  A damaged index
    is reported and built again; a damaged build is rebuilt by ``build()`` (_cached_build).
    ``build(first)``: first is True when there was no index (a first use, not a repair)."""
    first = True
    try:
        data = read_checked(index)
    except DamagedFile as e:
        report_damaged("FMU index", index, e.reason)
        data, first = None, False
    if data is not None:
        try:
            meta = json.loads(data)
            folder = root / meta["folder"]
            if _damage(folder, FMU_PAIR) is None:
                return folder / "catenary.fmu", folder / "pantograph.fmu", meta
        except (ValueError, KeyError, TypeError):
            pass                            # whole, but not an index of this version: built again
    meta = build(first)
    try:
        write_checked(index, json.dumps(meta).encode())
    except OSError:
        pass                                # an index that cannot be written costs the lookup next time
    return root / meta["folder"] / "catenary.fmu", root / meta["folder"] / "pantograph.fmu", meta


def cached_fmus_for_design(design, options: "SolverOptions", fmi_version: int = 2,
                           cache_root=None, kernel_speeds=None) -> tuple[Path, Path, dict]:
    """The FMUs of a catenary design, and what a master needs to know of its system (the
    contact wire's extent, the supports), without form-finding or discretising it when they
    are cached: a small index keyed by the design, the solver options and the sources points
    at the build.  On a miss the design is discretised and built as ``cached_fmus`` does.
    ``kernel_speeds``: the pantographs' speeds [m/s] for a design with the moving-load local
    deflection (its kernel is made for them and options.h; part of the key)."""
    root = cache_folder(cache_root)
    extra = ""
    if kernel_speeds is not None:
        from catenary_model.moving_contact import KERNEL_FORMAT
        extra = f"\0kernel{KERNEL_FORMAT}{[float(v) for v in kernel_speeds]!r}"
    key = hashlib.sha256(f"{_source_digest()}\0{design!r}\0{options!r}\0fmi{fmi_version}{extra}".encode()).hexdigest()[:24]

    def build(first: bool) -> dict:
        from catenary_model.discretise import discretise
        from catenary_model.moving_contact import with_contact_kernel
        if first and kernel_speeds is not None:   # the kernel comes first (≈ 10 s of a cold run): said before it
            first_use(f"computing the moving-load kernel and compiling catenary.fmu and pantograph.fmu "
                      f"(FMI {fmi_version}) for this catenary design", root)
        system = discretise(design)
        if kernel_speeds is not None:
            system = with_contact_kernel(system, kernel_speeds, options.h, root)
        cat, _ = cached_fmus(system, options, fmi_version, root, notice=not (first and kernel_speeds is not None))
        return {"folder": cat.parent.name, "section": [float(system.wire_x[0]), float(system.wire_x[-1])],
                "support_x": [float(x) for x in system.support_x]}
    return _indexed_fmus(root, root / "designs" / f"{key}.json", build)


def cached_model_fmu(model: str, fmi_version: int = 2, cache_root=None) -> Path:
    """``<model>.fmu`` of a model without resources (e.g. ``carbody``), built on first use
    and rebuilt whenever the C sources or the variable tables change."""
    root = cache_folder(cache_root)
    key = hashlib.sha256((_source_digest() + model).encode()).hexdigest()[:20]
    d = _cached_build(root, f"{model}-fmi{fmi_version}-{key}", (f"{model}.fmu",),
                      lambda tmp: build_fmu(model, tmp, fmi_version, file_name=f"{model}.fmu"),
                      notice=f"compiling {model}.fmu (FMI {fmi_version})")
    return d / f"{model}.fmu"


def unzipped_in_cache(fmu, cache_root=None) -> Path | None:
    """An FMU of the cache, unzipped once beside it (``<name>.unzipped/``, made atomically) so
    that a run does not extract it into a temporary folder and delete it again (≈ 20 ms a
    run); None for an FMU outside the cache (the host then unzips it for the instance).  The
    FMU is checked against its build's manifest and the unzipped folder (binary, resources,
    model description) against its own, made from this very FMU, before anything loads it: a
    damaged folder is reported and unzipped again."""
    fmu = Path(fmu).resolve()
    root = cache_folder(cache_root).resolve()
    if root not in fmu.parents or not fmu.is_file():
        return None
    if (fmu.parent / MANIFEST).exists():
        reason = _damage(fmu.parent, (fmu.name,))
        if reason is not None:              # damaged since its lookup verified it: built again on the next
            report_damaged("FMU build", fmu.parent, reason)
            _discard(fmu.parent)
            raise BuildError(f"the cached FMU {fmu} was damaged while in use ({reason}); it is built again "
                             "on the next run")
    size, sha = _file_record(fmu)
    from fmpy import extract
    try:
        return _cached_build(fmu.parent, fmu.stem + ".unzipped", ("modelDescription.xml",),
                             lambda tmp: extract(str(fmu), str(tmp)), what="unzipped FMU",
                             source={"name": fmu.name, "size": size, "sha256": sha})
    except OSError:              # a read-only (shared) cache: the host unzips for the instance
        return None


def build_line_fmus(window, options: "SolverOptions", out_dir, fmi_version: int = 2, sanitize: bool = False,
                    platforms=None) -> tuple[Path, Path]:
    """``catenary.fmu`` for a line in a moving window (``catenary_model.window.MovingWindow``:
    its resource is ``catenary_windows.txt``, fmu_builder.resource.windows_text) and
    ``pantograph.fmu`` into ``out_dir``."""
    from .resource import WINDOWS_RESOURCE, windows_text
    out_dir = Path(out_dir)
    res = {WINDOWS_RESOURCE: windows_text(window, options).encode("ascii")}
    cat = build_fmu(catenary_spec(options), out_dir, fmi_version, resources=res, sanitize=sanitize,
                    file_name="catenary.fmu", platforms=platforms)
    pan = build_fmu("pantograph", out_dir, fmi_version, sanitize=sanitize, file_name="pantograph.fmu",
                    platforms=platforms)
    return cat, pan


def cached_line_fmus(window, options: "SolverOptions", fmi_version: int = 2,
                     cache_root=None) -> tuple[Path, Path, dict]:
    """The FMUs of a line in a moving window, built on first use, and what a master needs to
    know of it: keyed by the sources, the line's design, the window's settings and width and
    the solver options (building means forming every window system of the line, so the key
    is not the resource itself).  meta: "section" (the line's extent), "support_x" (its
    interior masts), "placements" (e0, e1, f0, f1, window per span of the trailing
    pantograph) and "window_dofs" (DOFs of each window system)."""
    root = cache_folder(cache_root)
    ident = (f"{_source_digest()}\0{window.line!r}\0{window.settings!r}\0{window.width}\0{options!r}"
             f"\0fmi{fmi_version}\0line")
    if window.kernel is not None:        # the moving-load kernel: made for these speeds and h
        from catenary_model.moving_contact import KERNEL_FORMAT
        ident += f"\0kernel{KERNEL_FORMAT}{list(window.kernel_speeds)!r}{window.kernel_step!r}"
    key = hashlib.sha256(ident.encode()).hexdigest()[:20]

    def build(first: bool) -> dict:          # (first use is said by _cached_build)
        from .resource import window_placements
        d = _cached_build(root, f"line-fmi{fmi_version}-{key}", FMU_PAIR,
                          lambda tmp: build_line_fmus(window, options, tmp, fmi_version),
                          notice=f"forming the line's moving-window systems and compiling catenary.fmu and "
                                 f"pantograph.fmu (FMI {fmi_version}) for this line")
        rows, reps = window_placements(window)
        sup = window.line.support_positions_array
        return {"folder": d.name, "section": [0.0, float(window.line.length)],
                "support_x": [float(x) for x in sup[1:-1]], "placements": [list(r) for r in rows],
                "window_dofs": [int(window.system(pl).n_dof) for pl in reps]}
    return _indexed_fmus(root, root / "lines" / f"{key}.json", build)
