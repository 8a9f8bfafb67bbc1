"""The distribution over a sweep's [sample] block — a Monte Carlo (e.g. over
``catenary.irregularity.seed``, issue 22): per combination of the other varied fields (a
[grid] or [[cases]] row), the statistics of every EN 50318 quantity over its sampled cases.

    DIR/distribution.json            {"sampled": [...], "groups": [{"inputs", "n", "pantographs": [...]}]}
    DIR/plots/distribution.png       σ, max, min: every sampled case and mean ± sd per group

Written by ``sweeps.cli`` after ``results.csv`` when the sweep has a [sample] block.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from numerics.files import atomic_write

PLOTTED = (("std_force_N", "σ [N]"), ("max_force_N", "max [N]"), ("min_force_N", "min [N]"))
NOT_RANGES = {"method", "n", "seed", "ranges"}


def sampled_paths(sweep) -> list[str]:
    """The field paths of the sweep file's [sample] block ([] without one)."""
    try:
        raw = tomllib.loads(Path(sweep.path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    s = raw.get("sample")
    if not isinstance(s, dict):
        return []
    keys = [k for k in s if k not in NOT_RANGES]
    if isinstance(s.get("ranges"), dict):
        keys += list(s["ranges"])
    return [k for k in sweep.varied if k in keys]


def _stats(v: list[float]) -> dict:
    a = np.asarray(v, float)
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min": float(a.min()), "p05": float(np.percentile(a, 5)), "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def distribution(sweep, records: dict) -> dict | None:
    """{"sampled", "grouped_by", "groups"}; None without a [sample] block or ok cases."""
    sampled = sampled_paths(sweep)
    if not sampled:
        return None
    from . import run_case
    keys = [k for k, _ in run_case.quantities() if k != "max_uplift_at_support_mm"]
    others = [p for p in sweep.varied if p not in sampled]
    groups: dict = {}
    for c in sweep.cases:
        r = records.get(c.id, {})
        if r.get("status") != "ok":
            continue
        g = json.dumps([c.inputs.get(p) for p in others])
        groups.setdefault(g, []).append(r["summary"])
    out = []
    for g, sums in groups.items():
        n_pan = max(len(s.get("pantographs", [])) for s in sums)
        pans = []
        for J in range(n_pan):
            q = {}
            for k in keys:
                v = [s["pantographs"][J].get(k) for s in sums if J < len(s.get("pantographs", []))]
                v = [x for x in v if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)]
                if v:
                    q[k] = _stats(v)
            pans.append(q)
        up = [s.get("max_uplift_at_support_mm") for s in sums]
        up = [x for x in up if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)]
        out.append({"inputs": dict(zip(others, json.loads(g))), "n": len(sums), "pantographs": pans,
                    **({"max_uplift_at_support_mm": _stats(up)} if up else {})})
    if not out:
        return None
    return {"sampled": sampled, "grouped_by": others, "groups": out}


def write_distribution(out: Path, sweep, records: dict, plots: bool = True) -> Path | None:
    d = distribution(sweep, records)
    if d is None:
        return None
    f = Path(out) / "distribution.json"
    atomic_write(f, json.dumps(d, indent=2))
    if plots:
        _plot(Path(out), sweep, records, d)
    return f


def _plot(out: Path, sweep, records: dict, d: dict) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    others = d["grouped_by"]
    xkey = others[0] if len(others) == 1 else None
    xs_all = [g["inputs"].get(xkey) for g in d["groups"]] if xkey else []
    numeric = bool(xkey) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs_all)
    ok = [c for c in sweep.cases if records.get(c.id, {}).get("status") == "ok"]
    n_pan = max(len(g["pantographs"]) for g in d["groups"])
    fig, axes = plt.subplots(n_pan, len(PLOTTED), figsize=(4.3 * len(PLOTTED), 3.4 * n_pan), squeeze=False)
    for J in range(n_pan):
        for ax, (k, label) in zip(axes[J], PLOTTED):
            if numeric:
                for c in ok:
                    s = records[c.id]["summary"]["pantographs"]
                    if J < len(s) and isinstance(s[J].get(k), (int, float)):
                        ax.plot(c.inputs[xkey], s[J][k], ".", color="0.6", ms=3)
                pts = sorted((g["inputs"][xkey], g["pantographs"][J][k]) for g in d["groups"]
                             if J < len(g["pantographs"]) and k in g["pantographs"][J])
                x = [p[0] for p in pts]
                m = np.array([p[1]["mean"] for p in pts]); s_ = np.array([p[1]["std"] for p in pts])
                ax.errorbar(x, m, yerr=s_, fmt="o-", color="tab:blue", capsize=3, lw=1.0,
                            label=f"mean ± sd over {pts[0][1]['n'] if pts else 0} samples")
                ax.set_xlabel(xkey)
                ax.legend(fontsize=7)
            else:
                for g in d["groups"]:
                    if J < len(g["pantographs"]) and k in g["pantographs"][J]:
                        vals = [records[c.id]["summary"]["pantographs"][J].get(k) for c in ok
                                if json.dumps([c.inputs.get(p) for p in others]) == json.dumps(list(g["inputs"].values()))
                                and J < len(records[c.id]["summary"]["pantographs"])]
                        ax.hist([v for v in vals if isinstance(v, (int, float))], bins=12, alpha=0.6,
                                label=", ".join(f"{p.rsplit('.', 1)[-1]} = {v}" for p, v in g["inputs"].items()) or None)
                ax.set_xlabel(label)
                ax.set_ylabel("cases")
                if others:
                    ax.legend(fontsize=6)
            ax.set_title(f"{label}" + (f", pantograph {J + 1}" if n_pan > 1 else ""), fontsize=9)
            ax.grid(alpha=0.3)
    fig.suptitle(f"{Path(sweep.path).stem}: distribution over {', '.join(d['sampled'])}", fontsize=10)
    fig.tight_layout()
    pdir = out / "plots"
    pdir.mkdir(parents=True, exist_ok=True)
    f = pdir / "distribution.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    return f
