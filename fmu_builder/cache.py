"""The FMUs of a catenary design, built on first use and cached.

The cache key is the hash of everything a binary is made from (the C sources, this
builder's Python files) plus the exported system, so a changed source or design rebuilds.
``CATENARY_COSIM_CACHE`` moves the cache (default ``~/.cache/catenary-cosim``).
"""
from __future__ import annotations

import hashlib
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from numerics.defaults import cache_folder
from numerics.files import atomic_write

from .build import FMU_SRC, build_fmu
from .resource import system_text

if TYPE_CHECKING:
    from catenary_model.discretise import CatenarySystem
    from catenary_model.options import SolverOptions

HERE = Path(__file__).resolve().parent


def _source_digest() -> str:
    """Hash of everything an FMU binary is made from (C sources, variable tables, builder)."""
    h = hashlib.sha256()
    files = sorted(p for p in FMU_SRC.rglob("*") if p.is_file() and p.suffix in (".c", ".h"))
    files += sorted(HERE.glob("*.py"))
    for p in files:
        h.update(p.as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def build_fmus(system: "CatenarySystem", options: "SolverOptions", out_dir, fmi_version: int = 2,
               sanitize: bool = False, platforms=None) -> tuple[Path, Path]:
    """Build ``catenary.fmu`` (this catenary design as its resource) and ``pantograph.fmu``
    into ``out_dir``; returns their paths.  ``platforms``: the binaries to put in (None = the
    host, "all", or a list of names; fmu_builder/platforms.py)."""
    out_dir = Path(out_dir)
    res = {"catenary_system.txt": system_text(system, options).encode("ascii")}
    cat = build_fmu("catenary", out_dir, fmi_version, resources=res, sanitize=sanitize,
                    file_name="catenary.fmu", platforms=platforms)
    pan = build_fmu("pantograph", out_dir, fmi_version, sanitize=sanitize, file_name="pantograph.fmu",
                    platforms=platforms)
    return cat, pan


def _cached_build(root: Path, name: str, files: tuple[str, ...], build) -> Path:
    """``root/name`` holding ``files``: found, or made by ``build(folder)`` in a temporary folder
    that is renamed into place (atomic: a concurrent builder either wins or finds it)."""
    d = root / name
    if all((d / f).exists() for f in files):
        return d
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="build-", dir=root))
    try:
        build(tmp)
        try:
            tmp.rename(d)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return d


def cached_fmus(system: "CatenarySystem", options: "SolverOptions", fmi_version: int = 2,
                cache_root=None) -> tuple[Path, Path]:
    """The FMUs for this system, built on first use and rebuilt whenever the C sources, the
    variable tables or the catenary design (its exported system) change."""
    root = cache_folder(cache_root)
    key = hashlib.sha256((_source_digest() + system_text(system, options)).encode()).hexdigest()[:20]
    d = _cached_build(root, f"fmi{fmi_version}-{key}", ("catenary.fmu", "pantograph.fmu"),
                      lambda tmp: build_fmus(system, options, tmp, fmi_version))
    return d / "catenary.fmu", d / "pantograph.fmu"


def _indexed_fmus(root: Path, index: Path, build) -> tuple[Path, Path, dict]:
    """(catenary.fmu, pantograph.fmu, meta) found through the small JSON ``index`` (meta's
    "folder" names the build under ``root``), or ``build()`` -> meta, written to the index
    (atomically) and returned."""
    import json
    try:
        meta = json.loads(index.read_text())
        cat, pan = root / meta["folder"] / "catenary.fmu", root / meta["folder"] / "pantograph.fmu"
        if cat.exists() and pan.exists():
            return cat, pan, meta
    except (OSError, ValueError, KeyError, TypeError):
        pass
    meta = build()
    atomic_write(index, json.dumps(meta))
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

    def build() -> dict:
        from catenary_model.discretise import discretise
        from catenary_model.moving_contact import with_contact_kernel
        system = discretise(design)
        if kernel_speeds is not None:
            system = with_contact_kernel(system, kernel_speeds, options.h, root)
        cat, _ = cached_fmus(system, options, fmi_version, root)
        return {"folder": cat.parent.name, "section": [float(system.wire_x[0]), float(system.wire_x[-1])],
                "support_x": [float(x) for x in system.support_x]}
    return _indexed_fmus(root, root / "designs" / f"{key}.json", build)


def cached_model_fmu(model: str, fmi_version: int = 2, cache_root=None) -> Path:
    """``<model>.fmu`` of a model without resources (e.g. ``carbody``), built on first use
    and rebuilt whenever the C sources or the variable tables change."""
    root = cache_folder(cache_root)
    key = hashlib.sha256((_source_digest() + model).encode()).hexdigest()[:20]
    d = _cached_build(root, f"{model}-fmi{fmi_version}-{key}", (f"{model}.fmu",),
                      lambda tmp: build_fmu(model, tmp, fmi_version, file_name=f"{model}.fmu"))
    return d / f"{model}.fmu"


def unzipped_in_cache(fmu, cache_root=None) -> Path | None:
    """An FMU of the cache, unzipped once beside it (``<name>.unzipped/``, made atomically) so
    that a run does not extract it into a temporary folder and delete it again (≈ 20 ms a
    run); None for an FMU outside the cache (the host then unzips it for the instance)."""
    fmu = Path(fmu).resolve()
    root = cache_folder(cache_root).resolve()
    if root not in fmu.parents or not fmu.is_file():
        return None
    from fmpy import extract
    try:
        return _cached_build(fmu.parent, fmu.stem + ".unzipped", ("modelDescription.xml",),
                             lambda tmp: extract(str(fmu), str(tmp)))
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
    cat = build_fmu("catenary", out_dir, fmi_version, resources=res, sanitize=sanitize,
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
    key = hashlib.sha256(ident.encode()).hexdigest()[:20]

    def build() -> dict:
        from .resource import window_placements
        d = _cached_build(root, f"line-fmi{fmi_version}-{key}", ("catenary.fmu", "pantograph.fmu"),
                          lambda tmp: build_line_fmus(window, options, tmp, fmi_version))
        rows, reps = window_placements(window)
        sup = window.line.support_positions_array
        return {"folder": d.name, "section": [0.0, float(window.line.length)],
                "support_x": [float(x) for x in sup[1:-1]], "placements": [list(r) for r in rows],
                "window_dofs": [int(window.system(pl).n_dof) for pl in reps]}
    return _indexed_fmus(root, root / "lines" / f"{key}.json", build)
