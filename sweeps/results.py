"""Sweep results on disk: one folder per case, written atomically the moment the case
finishes; resume by content hash; ``results.csv`` / ``results.json`` over all cases.

    DIR/cases/<case id>/scenario.toml   the case's full scenario (``catenary-cosim run`` it)
    DIR/cases/<case id>/summary.json    as ``catenary-cosim run --out`` writes it (ok cases)
    DIR/cases/<case id>/timeseries.csv  with --keep-timeseries (ok cases)
    DIR/cases/<case id>/result.json     status, message, inputs, wall time — written LAST:
                                        a case is finished exactly when this file exists
"""
from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

from numerics.files import atomic_path, atomic_write

from . import run_case

RESULT = "result.json"


def case_dir(out: Path, cid: str) -> Path:
    return Path(out) / "cases" / cid


# ---------------------------------------------------------------- a minimal TOML writer
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{v!r} has no TOML form here")
        r = repr(v)
        return r if any(c in r for c in ".eE") else r + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def toml_dumps(data: dict) -> str:
    """TOML text of a scenario dict (tables, sub-tables, arrays of tables, plain values)."""
    out: list[str] = []

    def table(prefix: str, d: dict, header: str | None):
        plain = {k: v for k, v in d.items()
                 if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        if header is not None:
            out.append(header)
        for k, v in plain.items():
            out.append(f"{_key(k)} = {_val(v)}")
        if header is not None or plain:
            out.append("")
        for k, v in d.items():
            name = f"{prefix}.{_key(k)}" if prefix else _key(k)
            if isinstance(v, dict):
                table(name, v, f"[{name}]")
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for x in v:
                    table(name, x, f"[[{name}]]")

    table("", data, None)
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------- per case
def write_case(out: Path, case, record: dict, columns: dict | None = None, summary: dict | None = None):
    """All files of one finished case, result.json last."""
    d = case_dir(out, case.id)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write(d / "scenario.toml", f"# sweep case {case.id}: {case.source}\n" + toml_dumps(case.data))
    if columns is not None:
        atomic_path(d / "timeseries.csv", lambda p: run_case.write_timeseries(p, columns))
    if summary is not None:
        atomic_write(d / "summary.json", json.dumps(summary, indent=2))
    atomic_write(d / RESULT, json.dumps(record, indent=2))


_MAX_CASE_FILE = 16 << 20       # a result.json / summary.json is a few KB: more is not ours


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _read_json(p: Path):
    """The JSON value of a case file; raises ValueError (what is wrong) or FileNotFoundError."""
    if p.is_dir():
        raise ValueError("a folder, not a file")
    with open(p, "rb") as fh:
        data = fh.read(_MAX_CASE_FILE + 1)
    if len(data) > _MAX_CASE_FILE:
        raise ValueError(f"more than {_MAX_CASE_FILE >> 20} MiB")
    try:
        return json.loads(data.decode("utf-8"))
    except RecursionError:
        raise ValueError("nested too deeply") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"not UTF-8 text (byte {e.start})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None


def _record_damage(rec, cid: str) -> str | None:
    """What is wrong with a result.json's content (as ``make_record`` writes it), or None."""
    if not isinstance(rec, dict):
        return f"a JSON {type(rec).__name__}, not the case's record"
    if rec.get("case") != cid:
        return f"'case' = {str(rec.get('case'))[:40]!r}, not this folder's case {cid}"
    if rec.get("status") not in ("ok", "failed"):
        return f"'status' = {str(rec.get('status'))[:40]!r}, not \"ok\" or \"failed\""
    for k, ok in (("message", lambda v: v is None or isinstance(v, str)),
                  ("worker", lambda v: v is None or isinstance(v, str)),
                  ("wall_time_s", lambda v: v is None or _is_num(v)),
                  ("inputs", lambda v: v is None or isinstance(v, dict)),
                  ("speed_class_kmh", lambda v: v is None or _is_num(v))):
        if not ok(rec.get(k)):
            return f"'{k}' has the wrong type ({type(rec.get(k)).__name__})"
    en = rec.get("en50318")
    if en is not None and not (isinstance(en, dict) and all(
            isinstance(e, dict) and isinstance(e.get("ok"), bool) for e in en.values())):
        return "'en50318' is not a table of {value, low, high, ok} entries"
    return None


def _summary_damage(summary) -> str | None:
    """What is wrong with a summary.json's content (as ``catenary-cosim run --out`` writes it)."""
    if not isinstance(summary, dict):
        return f"a JSON {type(summary).__name__}, not a summary"
    pans = summary.get("pantographs")
    if not isinstance(pans, list) or not pans or not all(isinstance(p, dict) for p in pans):
        return "'pantographs' is not a non-empty list of tables"
    for p in pans:
        for k, v in p.items():
            if k != "name" and not (_is_num(v) or v is None):
                return f"pantograph statistic '{k}' is not a number"
    for k in SUMMARY_SCALARS:
        if k in summary and not (_is_num(summary[k]) or summary[k] is None):
            return f"'{k}' is not a number"
    return None


def read_record(out: Path, cid: str, damaged: list | None = None) -> dict | None:
    """The case's record (with its summary if ok), or None if the case has to run: not
    finished (no result.json), or a file of it damaged — then ``(file, what is wrong)`` is
    appended to ``damaged``: resuming re-runs such a case rather than refusing the sweep (its
    other cases are fine, and re-running is what the user would do by hand)."""
    d = case_dir(out, cid)
    p = d / RESULT
    try:
        rec = _read_json(p)
        why = _record_damage(rec, cid)
    except FileNotFoundError:
        return None              # not finished: result.json is written last
    except (OSError, ValueError) as e:
        why = str(e) if isinstance(e, ValueError) else (e.strerror or type(e).__name__)
    if why is None and rec.get("status") == "ok":
        p = d / "summary.json"
        try:
            summary = _read_json(p)
            why = _summary_damage(summary)
        except FileNotFoundError:
            why = "missing, though result.json says the case is ok"
        except (OSError, ValueError) as e:
            why = str(e) if isinstance(e, ValueError) else (e.strerror or type(e).__name__)
        if why is None:
            rec["summary"] = summary
    if why is not None:
        if damaged is not None:
            damaged.append((p, why))
        return None
    return rec


def finished(out: Path, cases, keep_timeseries: bool, retry_failed: bool = True,
             damaged: list | None = None) -> dict[str, dict]:
    """{case id: record} of the cases that need no run: ok (with the time series if asked
    for) and, unless `retry_failed`, the failed ones; the damaged case files (which make
    their cases run again) are appended to ``damaged``."""
    done = {}
    for c in cases:
        rec = read_record(out, c.id, damaged)
        if rec is None:
            continue
        if rec.get("status") == "ok":
            if keep_timeseries and not (case_dir(out, c.id) / "timeseries.csv").exists():
                continue
            done[c.id] = rec
        elif not retry_failed:
            done[c.id] = rec
    return done


def make_record(case, status: str, message: str = "", wall_time_s: float | None = None,
                summary: dict | None = None, worker: str = "", en50318: dict | None = None) -> dict:
    rec = {"case": case.id, "index": case.index, "status": status, "message": message,
           "inputs": case.inputs, "source": case.source, "wall_time_s": wall_time_s,
           "worker": worker, "speed_class_kmh": case.speed_class_kmh}
    if en50318 is not None:
        rec["en50318"] = {k: {"value": v, "low": lo, "high": hi, "ok": ok} for k, (v, lo, hi, ok) in en50318.items()}
    if summary is not None:
        rec["summary"] = summary
    return rec


# ---------------------------------------------------------------- the tables
SUMMARY_SCALARS = ("max_uplift_at_support_mm", "simulated_time_s", "mean_iterations_per_step",
                   "mean_coupling_iterations", "max_slack_droppers")


def pantograph_stats(summary: dict) -> list[str]:
    keys = []
    for p in summary.get("pantographs", []):
        for k, v in p.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in keys:
                keys.append(k)
    return keys


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return v


def rows(sweep, records: dict[str, dict]) -> tuple[list[str], list[dict]]:
    """Column names and one row per case (in case order; a case with no record is 'missing')."""
    n_pan = max([len(r.get("summary", {}).get("pantographs", [])) for r in records.values()] + [1])
    stats: list[str] = []
    for r in records.values():
        for k in pantograph_stats(r.get("summary", {})):
            if k not in stats:
                stats.append(k)
    scalars = [k for k in SUMMARY_SCALARS if any(k in r.get("summary", {}) for r in records.values())]
    en_keys = [k for k, _ in run_case.quantities()]
    any_en = any("en50318" in r for r in records.values())
    cols = ["case", "index", "status"] + list(sweep.varied)
    cols += [f"p{J}.{k}" for J in range(n_pan) for k in stats] + scalars
    if any("discretisation" in r.get("summary", {}) for r in records.values()):
        cols.append("within_verified_bounds")   # the case's discretisation block (issue 23 item 6)
    if any_en:
        cols += ["en50318_speed_class", "en50318_all_in"] + [f"en50318.{k}" for k in en_keys]
    cols += ["wall_time_s", "worker", "message"]
    out = []
    for c in sweep.cases:
        r = records.get(c.id)
        row = {"case": c.id, "index": c.index, "status": r["status"] if r else "missing"}
        row.update({p: _cell(c.inputs.get(p)) for p in sweep.varied})
        if r:
            s = r.get("summary", {})
            for J, p in enumerate(s.get("pantographs", [])):
                for k in stats:
                    row[f"p{J}.{k}"] = _cell(p.get(k))
            for k in scalars:
                row[k] = _cell(s.get(k))
            if "discretisation" in s:
                row["within_verified_bounds"] = "yes" if s["discretisation"]["within_verified_bounds"] else "no"
            en = r.get("en50318")
            if en:
                row["en50318_speed_class"] = r.get("speed_class_kmh")
                row["en50318_all_in"] = "in" if all(e["ok"] for e in en.values()) else "out"
                for k in en_keys:
                    if k in en:
                        row[f"en50318.{k}"] = "in" if en[k]["ok"] else "out"
            row["wall_time_s"] = _cell(r.get("wall_time_s"))
            row["worker"] = r.get("worker", "")
            row["message"] = (r.get("message") or "").replace("\n", " | ")
        out.append(row)
    return cols, out


def not_within_bounds(records: dict[str, dict]) -> int:
    """How many finished cases' discretisation is not within the verified bounds."""
    return sum(1 for r in records.values()
               if not r.get("summary", {}).get("discretisation", {}).get("within_verified_bounds", True))


def write_tables(out: Path, sweep, records: dict[str, dict], extra: dict | None = None):
    cols, table = rows(sweep, records)

    def w(fh):
        wr = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        wr.writeheader()
        for r in table:
            wr.writerow(r)
    atomic_write(Path(out) / "results.csv", writer=w)
    n_failed = sum(1 for r in table if r["status"] == "failed")
    doc = {"sweep": str(sweep.path), "scenario": str(sweep.base_path), "mode": sweep.mode,
           "coupling": sweep.coupling, "set": sweep.fixed, "varied": sweep.varied,
           "n_cases": len(sweep.cases), "n_ok": sum(1 for r in table if r["status"] == "ok"),
           "n_failed": n_failed, "n_missing": sum(1 for r in table if r["status"] == "missing"),
           **(extra or {}),
           "cases": [records.get(c.id) or {"case": c.id, "index": c.index, "status": "missing",
                                            "inputs": c.inputs, "source": c.source} for c in sweep.cases]}
    atomic_write(Path(out) / "results.json", json.dumps(doc, indent=2))
    return cols, table
