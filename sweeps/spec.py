"""Sweep files (TOML): parse and check, then generate the cases (docs/sweeps.md).

    [sweep]
    scenario = "en50318_300"          # bundled name, or a path (relative to the sweep file)
    mode = "cosim"                    # or "monolithic"
    coupling = "iterative"            # optional: cosim.coupling of every case (default: the scenario's)
    on_invalid = "error"              # or "record": cases the scenario checks refuse

    [set]                             # optional: fixed changes applied to every case
    "catenary.n_spans" = 4

    [grid]                            # full factorial
    "catenary.droppers.kappa" = [0.0, 0.01]
    "run.speed_kmh" = [250.0, 300.0]

    [[cases]]                         # a list of cases (or [cases] with equal-length lists)
    "pantographs[0].static_force" = 110.0

    [sample]                          # seeded random / Latin hypercube within ranges
    method = "lhs"                    # or "random"
    n = 40
    seed = 1
    "catenary.contact_wire.tension" = [18000.0, 24000.0]

The blocks present are combined as a Cartesian product (grid × cases × sample); a field may
be varied by one block only.  Every case is the base scenario's parsed TOML with the field
paths applied, loaded by the same checks as a scenario file before anything runs.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from . import run_case

_LIMITS = run_case.work_limits()          # simulation.budget, through the one adapter
MAX_SWEEP_CASES = _LIMITS.MAX_SWEEP_CASES
MAX_SWEEP_FILE_BYTES = _LIMITS.MAX_SWEEP_FILE_BYTES
check_sweep_cases = _LIMITS.check_sweep_cases

TOP_KEYS = {"sweep", "set", "grid", "cases", "sample"}
SWEEP_KEYS = {"scenario": "a bundled scenario name or a path to a scenario file",
              "mode": '"cosim" or "monolithic"',
              "coupling": "one of the scenario's cosim.coupling values",
              "on_invalid": '"error" (default: refuse the sweep) or "record" (record such cases as failed)',
              "description": "a string"}
MODES = ("cosim", "monolithic")
SAMPLE_KEYS = {"method", "n", "seed"}
SAMPLE_METHODS = ("lhs", "random")
_STEP = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class SweepError(ValueError):
    """A bad sweep file or case; the message names the file (and the case) and is one line."""


@dataclass(frozen=True)
class Case:
    index: int                 # 1-based, in generation order
    id: str                    # content hash of the full scenario and the mode
    inputs: dict               # {field path: value} varied by this case (the [set] ones not)
    data: dict = field(repr=False)   # the case's full scenario (parsed TOML dict)
    source: str = ""           # "studies/study.toml, case 3 (run.speed_kmh = 300.0)"
    invalid: str | None = None       # the check's message when on_invalid = "record" refused it
    speed_class_kmh: int | None = None   # EN 50318 range set of this case's scenario


@dataclass
class Sweep:
    path: Path
    base_path: Path
    base: dict
    mode: str
    coupling: str | None
    on_invalid: str
    fixed: dict
    varied: list[str]          # field paths in column order
    cases: list[Case]
    grid_shape: dict           # {path: values} when the cases are a pure [grid], else {}
    duplicates: int = 0
    speed_class_kmh: int | None = None


def _fmt(v) -> str:
    return repr(v) if not isinstance(v, str) else json.dumps(v)


def _canonical(obj):
    """JSON-stable form: ints as floats (TOML 250 and 250.0 are the same scenario value)."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (int, float)):
        return float(obj)
    if isinstance(obj, dict):
        return {k: _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    return obj


def case_id(data: dict, mode: str) -> str:
    text = json.dumps({"scenario": _canonical(data), "mode": mode}, sort_keys=True,
                      separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_path(path: str) -> list:
    """'pantographs[1].start_position' -> ['pantographs', 1, 'start_position']."""
    if not isinstance(path, str) or not path:
        raise ValueError("a field path such as catenary.droppers.kappa or pantographs[0].static_force")
    out = []
    for part in path.split("."):
        m = _STEP.match(part)
        if not m:
            raise ValueError(f"'{part}' is not a name or name[index]")
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def apply_path(data: dict, path: str, value, tables: dict[str, set[str]]):
    """Set the field at `path` in the scenario dict (in place).  Raises ValueError with what
    is wrong: an unknown table or field, or an index out of range."""
    steps = parse_path(path)
    if steps[0] not in {t.split(".")[0] for t in tables}:
        raise ValueError(f"unknown table '{steps[0]}' (tables: {sorted({t.split('.')[0] for t in tables})})")
    node, table, i = data, "", 0
    while i < len(steps):
        s = steps[i]
        if isinstance(s, int):
            raise ValueError(f"'{steps[i - 1]}' takes no index here")
        key = f"{table}.{s}" if table else s
        if key in tables:                               # a table (or the pantographs array)
            if key == "pantographs":
                pans = node.get("pantographs")
                if i + 1 >= len(steps) or not isinstance(steps[i + 1], int):
                    raise ValueError("pantographs needs an index: pantographs[0].static_force")
                k = steps[i + 1]
                n = len(pans) if isinstance(pans, list) else 0
                if k >= n:
                    raise ValueError(f"index {k} out of range: the base scenario has {n} pantograph(s) "
                                     f"(pantographs[0]..pantographs[{n - 1}])")
                node, i = pans[k], i + 2
            else:
                sub = node.setdefault(s, {})
                if not isinstance(sub, dict):
                    raise ValueError(f"'{key}' is not a table in the base scenario")
                node, i = sub, i + 1
            table = key
            if i >= len(steps):
                raise ValueError(f"'{key}' is a table, not a field (fields: {sorted(tables[key])})")
            continue
        if not table:
            raise ValueError(f"unknown table '{s}'")
        if s not in tables[table]:
            subs = sorted(t.rsplit(".", 1)[1] for t in tables if t.startswith(table + ".")
                          and t.count(".") == table.count(".") + 1)
            raise ValueError(f"unknown field '{s}' of [{table}] (fields: {sorted(tables[table])}"
                             + (f"; tables: {subs}" if subs else "") + ")")
        idx = steps[i + 1:]
        if not idx:
            node[s] = copy.deepcopy(value)
            return
        if any(not isinstance(x, int) for x in idx):
            raise ValueError(f"'{s}' is a field: nothing can follow its index")
        cur = node.get(s)
        for depth, k in enumerate(idx):
            if not isinstance(cur, list) or k >= len(cur):
                n = len(cur) if isinstance(cur, list) else 0
                raise ValueError(f"index {k} out of range: '{s}' has {n} element(s) in the base scenario")
            if depth == len(idx) - 1:
                cur[k] = copy.deepcopy(value)
                return
            cur = cur[k]
    raise ValueError("the path names no field")


def _err(where: str, key, value, allowed: str) -> SweepError:
    return SweepError(f"{where}: '{key}' = {value!r} is not allowed: {allowed}")


def _is_value(v) -> bool:
    if isinstance(v, bool) or isinstance(v, str):
        return True
    if isinstance(v, (int, float)):
        return math.isfinite(v)
    if isinstance(v, list):
        return all(_is_value(x) for x in v)
    return False


def _resolve_base(sweep_path: Path, name) -> Path:
    if not isinstance(name, str) or not name:
        raise _err(f"{sweep_path}: [sweep]", "scenario", name, SWEEP_KEYS["scenario"])
    p = Path(name)
    for cand in ([p] if p.is_absolute() else [sweep_path.parent / p, p]):
        if cand.is_file():
            return cand
    b = run_case.bundled_scenario(name)
    if b is not None:
        return b
    raise _err(f"{sweep_path}: [sweep]", "scenario", name,
               f"a scenario file, or a bundled name: {run_case.bundled_names()}")


def _block_grid(where, tbl) -> tuple[list[str], list[list]]:
    """The grid's field paths and their value lists; the cases are their product, generated
    only once its size has been checked (``_count_cases``)."""
    if not isinstance(tbl, dict) or not tbl:
        raise SweepError(f"{where}: [grid] must be a table of \"field path\" = [values] (one or more)")
    paths, values = [], []
    for k, v in tbl.items():
        if not isinstance(v, list) or not v:
            raise _err(f"{where}: [grid]", k, v, "a non-empty list of values")
        if not all(_is_value(x) for x in v):
            raise _err(f"{where}: [grid]", k, v, "a list of numbers, strings, booleans or lists")
        paths.append(k)
        values.append(v)
    return paths, values


def _block_cases(where, cases) -> tuple[list[str], list[list]]:
    if isinstance(cases, dict):                      # [cases] "field" = [v1, v2, ...] zipped
        if not cases:
            raise SweepError(f"{where}: [cases] is empty")
        lens = set()
        for k, v in cases.items():
            if not isinstance(v, list) or not v:
                raise _err(f"{where}: [cases]", k, v, "a non-empty list of values (one per case)")
            lens.add(len(v))
        if len(lens) != 1:
            raise SweepError(f"{where}: [cases] lists have different lengths {sorted(lens)}: "
                             "one value per case in every list")
        paths = list(cases)
        rows = [dict(zip(paths, vals)) for vals in zip(*cases.values())]
    elif isinstance(cases, list):                    # [[cases]] tables
        if not cases:
            raise SweepError(f"{where}: [[cases]] is an empty list")
        rows = cases
        paths = []
        for j, c in enumerate(rows):
            if not isinstance(c, dict) or not c:
                raise _err(f"{where}: [[cases]]", f"cases[{j}]", c, "a table of \"field path\" = value (one or more)")
            for k in c:
                if k not in paths:
                    paths.append(k)
    else:
        raise _err(where, "cases", cases, "[[cases]] tables, or a [cases] table of equal-length lists")
    if len(rows) > MAX_SWEEP_CASES:                  # before a row is checked or copied
        raise SweepError(f"{where}: the number of cases = {len(rows)} ([cases]) is not allowed: "
                         + check_sweep_cases(len(rows)))
    out = []
    for j, c in enumerate(rows):
        for k, v in c.items():
            if not _is_value(v):
                raise _err(f"{where}: cases[{j}]", k, v, "a number, string, boolean or list")
        out.append([c.get(p, _UNSET) for p in paths])
    return paths, out


_UNSET = object()


def _check_sample(where, tbl) -> int:
    """The [sample] table's n (checked against the limit before anything is drawn)."""
    if not isinstance(tbl, dict):
        raise _err(where, "sample", tbl, "a [sample] table")
    n = tbl.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_SWEEP_CASES:
        raise _err(f"{where}: [sample]", "n", n, f"an integer number of cases in [1, {MAX_SWEEP_CASES}] "
                   "(simulation.budget.MAX_SWEEP_CASES)")
    return n


def _block_sample(where, tbl) -> tuple[list[str], int, object]:
    """Paths, n and a function that draws the n rows (called once the sweep's size is checked)."""
    n = _check_sample(where, tbl)
    method = tbl.get("method", "lhs")
    if method not in SAMPLE_METHODS:
        raise _err(f"{where}: [sample]", "method", method, f"one of {list(SAMPLE_METHODS)}")
    seed = tbl.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(f"{where}: [sample]", "seed", seed, "a non-negative integer")
    ranges = {k: v for k, v in tbl.items() if k not in SAMPLE_KEYS}
    if isinstance(ranges.get("ranges"), dict):       # [sample.ranges] sub-table, same meaning
        ranges.update(ranges.pop("ranges"))
    if not ranges:
        raise SweepError(f"{where}: [sample] has no ranges: add \"field path\" = [low, high]")
    kinds = []
    for k, v in ranges.items():
        ok = (isinstance(v, list) and len(v) == 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
              and v[0] < v[1])
        if not ok:
            raise _err(f"{where}: [sample]", k, v, "a range [low, high] of two numbers, low < high "
                       "(two integers sample integers)")
        kinds.append("int" if all(isinstance(x, int) for x in v) else "float")

    def draw() -> list[list]:
        import numpy as np
        rng = np.random.default_rng(seed)
        d = len(ranges)
        if method == "lhs":
            u = (np.argsort(rng.random((d, n)), axis=1) + rng.random((d, n))) / n
        else:
            u = rng.random((d, n))
        cols = []
        for (k, (lo, hi)), kind, ud in zip(ranges.items(), kinds, u):
            if kind == "int":
                cols.append([int(min(hi, lo + math.floor(x * (hi - lo + 1)))) for x in ud])
            else:
                cols.append([float(lo + x * (hi - lo)) for x in ud])
        return [list(r) for r in zip(*cols)]
    return list(ranges), n, draw


def _count_cases(where, blocks) -> int:
    """The number of cases (the product of the blocks' sizes), refused above the limit before
    a single case is generated (a [grid] of 3 fields × 100 values is 10⁶ cases)."""
    n = math.prod(count for _, _, count, _ in blocks)
    if n > MAX_SWEEP_CASES:
        sizes = " × ".join(f"{count} ([{kind}])" for kind, _, count, _ in blocks)
        grid = [b for b in blocks if b[0] == "grid"]
        if grid and len(blocks) == 1:
            sizes = " × ".join(str(len(v)) for v in grid[0][3]) + " values of [grid]"
        raise SweepError(f"{where}: the number of cases = {n} ({sizes}) is not allowed: "
                         + check_sweep_cases(n))
    return n


def _read_toml(path: Path, what: str, where: str) -> dict:
    """A TOML file's table, through the scenario files' own reader (simulation.input_files:
    a regular file of at most simulation.budget.MAX_SWEEP_FILE_BYTES, refused before reading
    otherwise; encoding, syntax, nesting too deep): every way it can be wrong is one SweepError
    naming the file."""
    try:
        return run_case.read_toml(path, what, MAX_SWEEP_FILE_BYTES)
    except run_case.scenario_error_class() as e:
        if e.allowed == "valid TOML":          # the parser's own message says what is wrong
            msg = f"{path}: not valid TOML: {e.value}"
        else:
            msg = str(e)
        raise SweepError(msg if str(path) == where else f"{where}: {what}: {msg}") from None


def load_sweep(path: str | Path) -> Sweep:
    """Read and check the sweep file, then generate and check every case.  Raises
    SweepError (one line) on any bad input; nothing is run."""
    path = Path(path)
    try:
        return _load_sweep(path)
    except RecursionError:        # a value nested deeply enough for tomllib, too deep for a copy
        raise SweepError(f"{path}: a value is nested too deeply (lists of lists of ...): "
                         "at most a few hundred levels") from None


def _load_sweep(path: Path) -> Sweep:
    if not path.exists() and not path.is_symlink():
        raise SweepError(f"{path}: no such sweep file")
    raw = _read_toml(path, "sweep file", str(path))
    where = str(path)
    for k in raw:
        if k not in TOP_KEYS:
            raise _err(where, k, raw[k], f"one of the tables {sorted(TOP_KEYS)}")
    sw = raw.get("sweep")
    if not isinstance(sw, dict):
        raise SweepError(f"{where}: a [sweep] table with scenario = \"...\" is required")
    for k in sw:
        if k not in SWEEP_KEYS:
            raise _err(f"{where}: [sweep]", k, sw[k], f"a known key of [sweep]: {sorted(SWEEP_KEYS)}")
    if "scenario" not in sw:
        raise SweepError(f"{where}: [sweep] scenario is required ({SWEEP_KEYS['scenario']})")
    base_path = _resolve_base(path, sw["scenario"])
    mode = sw.get("mode", "cosim")
    if mode not in MODES:
        raise _err(f"{where}: [sweep]", "mode", mode, SWEEP_KEYS["mode"])
    coupling = sw.get("coupling")
    if coupling is not None and coupling not in run_case.couplings():
        raise _err(f"{where}: [sweep]", "coupling", coupling, f"one of {list(run_case.couplings())}")
    on_invalid = sw.get("on_invalid", "error")
    if on_invalid not in ("error", "record"):
        raise _err(f"{where}: [sweep]", "on_invalid", on_invalid, SWEEP_KEYS["on_invalid"])
    if "description" in sw and not isinstance(sw["description"], str):
        raise _err(f"{where}: [sweep]", "description", sw["description"], "a string")
    ScenarioError = run_case.scenario_error_class()
    base = _read_toml(base_path, "base scenario", where)
    # a measured contact-wire profile is named relative to its scenario file (issue 22): the
    # cases are checked under the sweep's name, so it is made absolute here
    irr = base.get("catenary", {}).get("irregularity") if isinstance(base.get("catenary"), dict) else None
    if isinstance(irr, dict) and isinstance(irr.get("profile"), str) and not Path(irr["profile"]).is_absolute():
        irr["profile"] = str((base_path.parent / irr["profile"]).resolve())
    try:
        base_sc = run_case.check_case(copy.deepcopy(base), str(base_path), mode)
    except ScenarioError as e:
        raise SweepError(f"{where}: base scenario: {e}") from None
    tables = run_case.scenario_tables()

    fixed = raw.get("set", {})
    if not isinstance(fixed, dict):
        raise _err(where, "set", fixed, "a [set] table of \"field path\" = value")
    for k, v in fixed.items():
        if not _is_value(v):
            raise _err(f"{where}: [set]", k, v, "a number, string, boolean or list")

    blocks = []                  # (kind, paths, number of rows, what makes the rows)
    if "grid" in raw:
        paths, values = _block_grid(where, raw["grid"])
        blocks.append(("grid", paths, math.prod(len(v) for v in values), values))
    if "cases" in raw:
        paths, rows = _block_cases(where, raw["cases"])
        blocks.append(("cases", paths, len(rows), rows))
    if "sample" in raw:
        blocks.append(("sample",) + _block_sample(where, raw["sample"]))
    if not blocks:
        raise SweepError(f"{where}: nothing to vary: add a [grid], [[cases]] or [sample] table")
    varied, owner = [], {}
    for kind, paths, _, _ in blocks:
        for p in paths:
            if p in owner or p in fixed:
                raise SweepError(f"{where}: '{p}' is varied in [{kind}] and also "
                                 f"{'set in [set]' if p in fixed else f'varied in [{owner[p]}]'}: once only")
            owner[p] = kind
            varied.append(p)
    if coupling is not None and mode == "monolithic":
        raise SweepError(f"{where}: [sweep] coupling = {coupling!r} applies to mode = \"cosim\" only")

    _count_cases(where, blocks)  # before a single case is generated
    rows_of = {"grid": lambda values: itertools.product(*values), "cases": lambda rows: rows,
               "sample": lambda draw: draw()}
    cases, seen, dups = [], set(), 0
    for combo in itertools.product(*(rows_of[kind](make) for kind, _, _, make in blocks)):
        inputs = {}
        for (_, paths, _, _), row in zip(blocks, combo):
            inputs.update({p: v for p, v in zip(paths, row) if v is not _UNSET})
        index = len(cases) + dups + 1
        label = ", ".join(f"{p} = {_fmt(v)}" for p, v in inputs.items())
        source = f"{path}, case {index} ({label})"
        data = copy.deepcopy(base)
        for p, v in list(fixed.items()) + list(inputs.items()):
            try:
                apply_path(data, p, v, tables)
            except ValueError as e:
                blk = "set" if p in fixed else owner[p]
                raise SweepError(f"{source}: [{blk}] field path '{p}': {e}") from None
        if coupling is not None:
            data.setdefault("cosim", {})["coupling"] = coupling
        invalid, sclass = None, None
        try:
            sclass = run_case.speed_class(run_case.check_case(data, source, mode))
        except ScenarioError as e:
            if on_invalid == "error":
                raise SweepError(str(e)) from None
            invalid = str(e)
        cid = case_id(data, mode)
        if cid in seen:
            dups += 1
            continue
        seen.add(cid)
        cases.append(Case(index, cid, inputs, data, source, invalid, sclass))
    grid_shape = dict(zip(blocks[0][1], [sorted(set(map(_hashable, col)), key=_sortkey)
                                         for col in blocks[0][3]])) \
        if len(blocks) == 1 and blocks[0][0] == "grid" else {}
    return Sweep(path, base_path, base, mode, coupling, on_invalid, dict(fixed), varied, cases,
                 grid_shape, dups, run_case.speed_class(base_sc))


def _hashable(v):
    return json.dumps(v) if isinstance(v, list) else v


def _sortkey(v):
    return (0, v, "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0, str(v))
