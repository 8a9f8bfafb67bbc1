"""A run's summary (the content of summary.json; its keys are stable, see the README) and the
statistics table printed for it."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluation.en50318 import QUANTITIES
from evaluation.statistics import ContactStatistics, contact_statistics, filtered_force, max_uplift_at_supports
from numerics.run_result import RunResult, chunk_steps

from .case import Scenario, evaluation_window, is_line, line_design
from .discretisation import accuracy_block


def summarize(sc: Scenario, r: RunResult) -> dict:
    """EN 50318 statistics per pantograph over the evaluation window, the largest uplift at
    the supports in it, and the run's facts; the same keys for both modes plus each mode's own."""
    win = evaluation_window(sc)
    names = [p.design.name for p in sc.pantographs]
    if r.store is not None:          # a long run on disk: the same statistics, chunk by chunk
        st = streamed_statistics(sc, r)
        pans = [st.contact(J, win).as_dict() for J in range(len(names))]
    else:
        pans = [contact_statistics(names[J], r.t, r.x[J], r.force[J], win, sc.evaluation.cutoff_hz,
                                   sc.evaluation.filter).as_dict() for J in range(len(names))]
    out = {"scenario": sc.name, "mode": r.mode, "pantographs": pans,
           "max_uplift_at_support_mm": 1e3 * max_uplift_at_supports(r.support_x, _uplift(r), win),
           "simulated_time_s": float(r.t[-1]), "wall_time_s": float(r.wall_time),
           "mean_iterations_per_step": float(r.mean_iterations),
           "evaluation_window_m": list(win), "speed_kmh": sc.run.speed * 3.6,
           "kappa": sc.catenary.droppers.kappa, "dropper_law": sc.catenary.droppers.law}
    if is_line(sc):
        out.update(line_summary(sc, r))
    if r.mode == "monolithic":
        o = r.details["options"]
        out.update(algorithm=o.algorithm, time_step_s=o.h, max_slack_droppers=r.max_slack_count())
        out["discretisation"] = accuracy_block(sc, r.mode, time_step=o.h, beta=o.beta)
    elif r.mode == "cosim":
        out.update(coupling=r.details["coupling"], communication_step_s=r.details["communication_step"],
                   fmi_version=r.details["fmi_version"], mean_coupling_iterations=r.mean_coupling_iterations)
        out["discretisation"] = accuracy_block(sc, r.mode, coupling=r.details["coupling"],
                                               communication_step=r.details["communication_step"])
    return out


def statistics_table(summary: dict) -> str:
    lines = [f"Scenario {summary['scenario']} ({summary['mode']}), window "
             f"{summary['evaluation_window_m'][0]:g}–{summary['evaluation_window_m'][1]:g} m"]
    names = [p["name"] for p in summary["pantographs"]]
    lines.append(f"{'quantity':<32}" + "".join(f"{n:>14}" for n in names))
    for key, label in QUANTITIES:
        if key == "max_uplift_at_support_mm":
            lines.append(f"{label:<32}{summary[key]:>14.2f}")
        else:
            lines.append(f"{label:<32}" + "".join(f"{p[key]:>14.2f}" for p in summary["pantographs"]))
    lines.extend(line_tables(summary))
    if "discretisation" in summary:
        lines.append(discretisation_line(summary["discretisation"]))
    lines.append(f"simulated {summary['simulated_time_s']:.2f} s in {summary['wall_time_s']:.2f} s wall "
                 f"(real-time factor {summary['simulated_time_s'] / max(summary['wall_time_s'], 1e-9):.1f}), "
                 f"{summary['mean_iterations_per_step']:.2f} iterations/step")
    return "\n".join(lines)


def discretisation_line(d: dict) -> str:
    """The discretisation and its estimated error, one line under the table."""
    head = (f"discretisation ({d['chosen']}): {d['element_length_m']:g} m, {1e3 * d['time_step_s']:g} ms, "
            f"beta {d['beta']:.4g}, local_deflection {d['local_deflection']}")
    e = d["estimated_error"]
    if e is None:
        return f"{head}; estimated error unknown: {d['why_not']}"
    est = (f"estimated error σ {e['std_force_percent']:+.2f} %, max {e['max_force_N']:+.2f} N, "
           f"min {e['min_force_N']:+.2f} N, uplift {e['max_uplift_at_support_mm']:+.3f} mm")
    verdict = "within the verified bounds" if d["within_verified_bounds"] else f"not within the bounds: {d['why_not']}"
    return f"{head}; {est} ({verdict})"


MAX_SECTION_ROWS = 60        # a longer line's per-section rows are in summary.json only


def line_tables(summary: dict) -> list[str]:
    """A line's per-section and per-overlap rows (σ, max, min of the filtered force and the loss
    of contact per pantograph, the largest uplift), as summary.json holds them."""
    ln = summary.get("line")
    if not ln:
        return []
    names = [p["name"] for p in summary["pantographs"]]

    def cells(stats):
        return "".join(f"{'—':>30}" if p is None else
                       f"{p['std_force_N']:>8.2f}{p['max_force_N']:>8.1f}{p['min_force_N']:>8.1f}"
                       f"{p['loss_of_contact_percent']:>6.2f}" for p in stats)

    head = "".join(f"{n[:28]:>30}" for n in names)
    units = "".join(f"{'σ [N]':>8}{'max':>8}{'min':>8}{'loss%':>6}" for _ in names)
    out = []
    rows = ln["per_section"]
    if len(rows) <= MAX_SECTION_ROWS:
        out.append(f"{'':<32}" + head)
        out.append(f"{'section':<10}{'from–to [m]':<22}" + units + f"{'uplift [mm]':>12}")
        for row in rows:
            span = f"{row['window_m'][0]:.0f}–{row['window_m'][1]:.0f}"
            u = row["max_uplift_at_support_mm"]
            out.append(f"{row['section']:<10}{span:<22}" + cells(row["pantographs"])
                       + (f"{u:>12.2f}" if u is not None else f"{'—':>12}"))
    else:
        out.append(f"({len(rows)} sections: their statistics are in summary.json, line.per_section)")
    if ln.get("per_overlap"):
        out.append(f"{'overlap':<10}{'from–to [m]':<22}" + units + f"{'crossing [m]':>14}")
        for row in ln["per_overlap"]:
            span = f"{row['start_m']:.0f}–{row['end_m']:.0f}"
            out.append(f"{row['overlap']:<10}{span:<22}" + cells(row["pantographs"]) + f"{row['crossing_m']:>14.1f}")
    return out


def timeseries_columns(sc: Scenario, r: RunResult) -> dict:
    """timeseries.csv: the time, per pantograph its position, contact force, head and wire
    displacement (on a line with overlaps also the force on the later section's wire, 0 N
    outside the overlaps), and the uplift at every support."""
    def col(name, row, array):       # a long run: read from its store as the file is written
        return StoredSeries(r.store, name, row) if r.store is not None else array
    cols = {"time_s": col("t", 0, r.t)}
    for J, p in enumerate(sc.pantographs):
        n = p.design.name
        cols[f"{n}_x_m"] = col("x", J, r.x[J])
        cols[f"{n}_contact_force_N"] = col("force", J, r.force[J])
        cols[f"{n}_z_head_m"] = col("z_head", J, r.z_head[J])
        cols[f"{n}_z_wire_m"] = col("z_wire", J, r.z_wire[J])
        if r.force_split is not None:    # a line with overlaps: the part on the later section's wire
            cols[f"{n}_force_on_later_wire_N"] = col("force_split", J, r.force_split[J])
    for k in range(r.uplift.shape[0]):
        cols[f"uplift_support_{k + 1}_m"] = col("uplift", k, r.uplift[k])
    return cols


class StoredSeries:
    """One row of a series in a run's ``SeriesStore``, sliced as an array is (``[a:b]``) by
    reading only those steps; ``np.asarray`` reads it whole."""

    def __init__(self, store, name: str, row: int):
        self.store, self.name, self.row = store, name, row

    def __len__(self) -> int:
        return self.store.nt

    def __getitem__(self, s: slice) -> np.ndarray:
        a, b, step = s.indices(self.store.nt)
        if step != 1:
            raise IndexError("a stored series is read in contiguous slices")
        return self.store.read(self.name, self.row, a, b)

    def __array__(self, dtype=None, copy=None):
        v = self.store.read(self.name, self.row)
        return v if dtype is None else v.astype(dtype)


def _uplift(r: RunResult):
    """(S, ≥1) uplift values whose maximum per support is the run's: the series, or the
    per-support maximum a moving-window run keeps instead (``RunResult.uplift_max``)."""
    if r.uplift_max is not None:
        return r.uplift_max[:, None]
    if r.store is not None:           # the largest value per support, chunk by chunk (exact)
        return r.store.row_max("uplift")[:, None]
    return r.uplift


def line_summary(sc: Scenario, r: RunResult) -> dict:
    """A line of sections (issue 12): the EN 50318 statistics per tensioning section (over
    all its spans; the first section holds the start-up) and σ of every two-span window
    along the line, per pantograph; the moving window's facts."""
    line = line_design(sc)
    names = [p.design.name for p in sc.pantographs]
    uplift = _uplift(r)
    st = streamed_statistics(sc, r) if r.store is not None else None

    def per_pantograph(w):
        out = []
        for J, n in enumerate(names):
            try:
                out.append((st.contact(J, w) if st is not None else contact_statistics(
                    n, r.t, r.x[J], r.force[J], w, sc.evaluation.cutoff_hz, sc.evaluation.filter)).as_dict())
            except ValueError:
                out.append(None)
        return out

    sections = []
    for k, w in enumerate(line.section_windows()):
        row = {"section": k + 1, "window_m": list(w), "pantographs": per_pantograph(w)}
        row["max_uplift_at_support_mm"] = 1e3 * max_uplift_at_supports(r.support_x, uplift, w) \
            if len(line.support_positions_array) > 2 else None
        sections.append(row)
    sup = line.support_positions_array
    along = {"x_m": [float(0.5 * (sup[i] + sup[i + 2])) for i in range(len(sup) - 2)]}
    for J, n in enumerate(names):
        if st is not None:
            along[f"{n}_std_force_N"] = st.two_span_std(J)
            continue
        filt = filtered_force(r.t, r.force[J], sc.evaluation.cutoff_hz, sc.evaluation.filter)
        sig = []
        for i in range(len(sup) - 2):
            sel = np.isfinite(filt) & (r.x[J] >= sup[i]) & (r.x[J] <= sup[i + 2])
            sig.append(float(np.std(filt[sel])) if sel.sum() >= 10 else None)
        along[f"{n}_std_force_N"] = sig
    wd = r.details.get("window")
    out = {"line": {"sections": line.section_count, "spans": line.n_spans, "length_m": line.length,
                    "per_section": sections, "two_span_std_along_line": along}}
    if line.overlaps():
        out["line"]["joins"] = "overlap"
        out["line"]["per_overlap"] = overlap_rows(line, r, per_pantograph)
    if wd is not None:
        out["line"]["moving_window"] = {"spans": wd["spans"], "dofs": wd["dofs"], "shifts": wd["shifts"],
                                        "systems_built": wd["systems"],
                                        "settings": {k: getattr(wd["settings"], k) for k in
                                                     ("spans_ahead", "spans_behind", "layer_spans", "layer_damping")}}
    return out


def overlap_rows(line, r: RunResult, per_pantograph) -> list[dict]:
    """Per overlap (issue 22 item 4): where it is, the contact force's statistics over it per
    pantograph (the 20 Hz filtered force's max, min, σ and the loss of contact, as per section)
    and how the force passed from the leaving wire to the entering one: the largest force on
    each wire at once (both in contact) and the stretch where both carried force."""
    rows = []
    for o in line.overlaps():
        w = (o.start, o.end)
        row = {"overlap": o.left + 1, "sections": [o.left + 1, o.left + 2], "start_m": o.start, "end_m": o.end,
               "crossing_m": o.crossing, "pantographs": per_pantograph(w), "transfer": []}
        for J in range(r.x.shape[0]):
            x, F = np.asarray(r.x[J]), np.asarray(r.force[J])
            S = np.asarray(r.force_split[J]) if r.force_split is not None else np.zeros_like(F)
            sel = (x >= o.start) & (x <= o.end) & np.isfinite(F)
            both = sel & (S > 0.0) & (F - S > 0.0)
            xs = x[both]
            row["transfer"].append({
                "both_wires_from_m": float(xs.min()) if xs.size else None,
                "both_wires_to_m": float(xs.max()) if xs.size else None,
                "max_force_entering_wire_N": float(S[sel].max()) if sel.any() else None,
                "max_force_leaving_wire_N": float((F - S)[sel].max()) if sel.any() else None})
        rows.append(row)
    return rows


def write_csv(path: Path, columns: dict) -> None:
    """timeseries.csv: a header of column names, one row per sample, written chunk_steps() rows
    at a time (a column may be a ``StoredSeries``: nothing is held whole)."""
    names = list(columns)
    nt = len(columns[names[0]]) if names else 0
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for a in range(0, nt, chunk_steps()):
            b = min(a + chunk_steps(), nt)
            block = np.column_stack([np.asarray(columns[n][a:b], float) for n in names])
            # repr of each float: round-trip exact (`evaluate` reads it back)
            w.writerows([list(map(repr, row)) for row in block.tolist()])


# ---------------------------------------------------------------------------------------
# A long run's statistics from its store (numerics.run_result.SeriesStore), chunk by chunk.
# Every number is the in-memory one to the bit: the filter is the same recursion in the same
# order with its state carried across chunks (forward pass streamed, backward pass over the
# forward output read back in reverse chunks, the same odd extension and end conditions as
# evaluation.filters.zero_phase); each window's samples are gathered in time order into one
# array, whose mean, σ, max, min and loss of contact are then taken exactly as
# evaluation.statistics.contact_statistics takes them.  What is held at once is one chunk and
# the samples of the windows the pantograph is in (a section, two spans), not the run.

def streamed_statistics(sc: Scenario, r: RunResult) -> "_StreamedStatistics":
    key = ("statistics", sc.evaluation.cutoff_hz, sc.evaluation.filter, tuple(evaluation_window(sc)))
    cache = r.store.cache
    if key not in cache:
        cache[key] = _StreamedStatistics(sc, r)
    return cache[key]


def _cascade(sos, state: list, x: list) -> list:
    """The second-order sections over x (changed in place), each from its ``state`` (s0, s1),
    which is left where the chunk ends: evaluation.filters._sections, continued."""
    for k, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        s0, s1 = state[k]
        for n, xn in enumerate(x):
            y = b0 * xn + s0
            s0 = b1 * xn - a1 * y + s1
            s1 = b2 * xn - a2 * y
            x[n] = y
        state[k] = (s0, s1)
    return x


def streamed_filtered_force(r: RunResult, J: int, cutoff_hz: float, kind: str) -> str:
    """The filtered contact force of pantograph J (evaluation.statistics.filtered_force) into
    the run's store; returns the series' name (row J)."""
    from evaluation.filters import butterworth
    st = r.store
    name = f"filtered_force_{kind}_{cutoff_hz!r}"
    done = st.cache.setdefault(("filtered", name), set())
    if name not in st.series:
        st.add(name, len(r.force), float)
    if J in done:
        return name
    nt = st.nt
    first = last = None
    for a, b in st.chunks():
        idx = np.flatnonzero(np.isfinite(st.read("force", J, a, b)))
        if len(idx):
            first = a + int(idx[0]) if first is None else first
            last = a + int(idx[-1])
    nan = np.full(min(chunk_steps(), nt), np.nan)
    for a, b in st.chunks():           # NaN off the line (a fresh series reads 0)
        st.write_row(name, J, a, nan[:b - a])
    if first is None:
        done.add(J)
        return name
    seg0, L = first, last + 1 - first

    def seg(a, b):                     # samples a .. b-1 of the segment, NaN as 0 (as filtered_force)
        return np.nan_to_num(st.read("force", J, seg0 + a, seg0 + b))

    def out(a, values):                # filtered samples a .. of the segment
        st.write_row(name, J, seg0 + a, values)
    dt = float(st.read("t", 0, 1, 2)[0] - st.read("t", 0, 0, 1)[0])
    if kind == "none":
        for a in range(0, L, chunk_steps()):
            out(a, seg(a, min(a + chunk_steps(), L)).copy())
    elif kind == "fft-brickwall":      # a whole-signal transform: not streamable, held for it
        from evaluation.statistics import lowpass
        out(0, lowpass(seg(0, L), dt, cutoff_hz, kind))
    else:
        order = {"butter4-zero-phase": 4, "butter2-zero-phase": 2, "butter4-causal": 4}[kind]
        sos, zi = butterworth(order, cutoff_hz, 1.0 / dt)
        if kind.endswith("causal"):
            x0 = float(seg(0, 1)[0])
            state = [(z0 * x0, z1 * x0) for z0, z1 in zi]
            for a in range(0, L, chunk_steps()):
                out(a, _cascade(sos, state, seg(a, min(a + chunk_steps(), L)).tolist()))
        else:
            _zero_phase_streamed(sos, zi, L, seg, out, st)
    done.add(J)
    return name


def _zero_phase_streamed(sos, zi, L: int, seg, out, st) -> None:
    """evaluation.filters.zero_phase over the segment seg(a, b) (L samples), by chunks."""
    import os
    pad = 3 * (2 * len(sos) + 1 - min(sum(r[2] == 0.0 for r in sos), sum(r[5] == 0.0 for r in sos)))
    if L <= pad:
        raise ValueError(f"the signal must be one-dimensional and longer than {pad} samples "
                         f"(got shape {(L,)})")
    x_first, x_last = seg(0, pad + 1), seg(L - pad - 1, L)
    head = 2 * x_first[0] - x_first[pad:0:-1]               # the odd extension, as zero_phase
    tail = 2 * x_last[-1] - x_last[-2:-(pad + 2):-1]
    E = L + 2 * pad
    path = os.path.join(st.dir, "forward.bin")             # the forward pass, read back reversed
    with open(path, "w+b") as fh:
        e0 = float(head[0])
        state = [(z0 * e0, z1 * e0) for z0, z1 in zi]
        fh.write(np.array(_cascade(sos, state, head.tolist())).tobytes())
        for a in range(0, L, chunk_steps()):
            fh.write(np.array(_cascade(sos, state, seg(a, min(a + chunk_steps(), L)).tolist())).tobytes())
        fh.write(np.array(_cascade(sos, state, tail.tolist())).tobytes())
        fh.flush()

        def forward(i0, i1):
            fh.seek(8 * i0)
            return np.frombuffer(fh.read(8 * (i1 - i0)), float)
        y_end = float(forward(E - 1, E)[0])
        state = [(z0 * y_end, z1 * y_end) for z0, z1 in zi]
        # backward from the extension's end down to index pad (the first kept sample)
        i1 = E
        while i1 > pad:
            i0 = max(i1 - chunk_steps(), pad)
            y = _cascade(sos, state, forward(i0, i1)[::-1].tolist())
            y.reverse()                                        # ext indices i0 .. i1-1
            lo, hi = max(i0, pad), min(i1, pad + L)
            if hi > lo:
                out(lo - pad, y[lo - i0:hi - i0])
            i1 = i0
    os.remove(path)


class _StreamedStatistics:
    """All the windows' statistics of a streamed run in one pass per pantograph: the evaluation
    window and every section (contact_statistics), the two-span windows of a line (σ)."""

    def __init__(self, sc: Scenario, r: RunResult):
        self.names = [p.design.name for p in sc.pantographs]
        win = tuple(evaluation_window(sc))
        contact = [win]
        two_span = []
        if is_line(sc):
            line = line_design(sc)
            contact += line.section_windows() + [(o.start, o.end) for o in line.overlaps()]
            sup = line.support_positions_array
            two_span = [(sup[i], sup[i + 2]) for i in range(len(sup) - 2)]
        self._contact, self._std, self._ran = {}, {}, {}
        for J in range(len(self.names)):
            fname = streamed_filtered_force(r, J, sc.evaluation.cutoff_hz, sc.evaluation.filter)
            self._pass(r.store, J, fname, contact, two_span)

    def _pass(self, st, J, fname, contact, two_span):
        wins = [(lo, hi, True) for lo, hi in contact] + [(lo, hi, False) for lo, hi in two_span]
        lo = np.array([w[0] for w in wins], float)
        hi = np.array([w[1] for w in wins], float)
        pieces = {i: ([], []) for i in range(len(wins))}
        result = {}
        ran, monotone, x_prev = False, True, -np.inf

        def finish(i):
            f_parts, raw_parts = pieces.pop(i)
            f = np.concatenate(f_parts) if f_parts else np.zeros(0)
            if wins[i][2]:
                raw = np.concatenate(raw_parts) if raw_parts else np.zeros(0)
                result[i] = None
                if len(f) >= 10:
                    m, s = float(f.mean()), float(f.std())
                    result[i] = ContactStatisticsRow(m, s, float(f.max()), float(f.min()),
                                                     float(100.0 * np.mean(raw <= 0.0)), int(len(f)))
            else:
                result[i] = float(np.std(f)) if len(f) >= 10 else None

        for a, b in st.chunks():
            x, F, f = st.read("x", J, a, b), st.read("force", J, a, b), st.read(fname, J, a, b)
            on = np.isfinite(F)
            ran = ran or bool(on.any())
            xmin, xmax = float(x.min()), float(x.max())
            monotone = monotone and bool(np.all(np.diff(x) >= 0)) and x[0] >= x_prev
            x_prev = float(x[-1])
            fin = np.isfinite(f)
            for i in np.flatnonzero((lo <= xmax) & (hi >= xmin)):
                if i not in pieces:
                    continue
                inside = (x >= wins[i][0]) & (x <= wins[i][1])
                sel = on & inside if wins[i][2] else fin & inside
                if sel.any():
                    pieces[i][0].append(f[sel])
                    if wins[i][2]:
                        pieces[i][1].append(F[sel])
            if monotone:                   # windows the pantograph has left for good
                for i in [i for i in pieces if hi[i] < x_prev]:
                    finish(i)
        for i in list(pieces):
            finish(i)
        self._ran[J] = ran
        self._contact[J] = {wins[i][:2]: result[i] for i in range(len(contact))}
        self._std[J] = [result[i] for i in range(len(contact), len(wins))]

    def contact(self, J: int, window) -> ContactStatistics:
        """contact_statistics(...) of pantograph J in ``window`` (the same ValueErrors)."""
        name = self.names[J]
        if not self._ran[J]:
            raise ValueError(f"pantograph {name!r} never ran on the section")
        row = self._contact[J][tuple(window)]
        if not isinstance(row, ContactStatisticsRow):
            raise ValueError(f"evaluation window {window} m holds fewer than 10 samples for {name!r}")
        m, s = row.mean, row.std
        return ContactStatistics(name=name, mean_force_N=m, std_force_N=s, stat_max_N=m + 3 * s,
                                 stat_min_N=m - 3 * s, max_force_N=row.max, min_force_N=row.min,
                                 loss_of_contact_percent=row.loss, n_samples=row.n)

    def two_span_std(self, J: int) -> list:
        return list(self._std[J])


@dataclass
class ContactStatisticsRow:
    mean: float
    std: float
    max: float
    min: float
    loss: float
    n: int


PLOT_BINS = 4000        # a long run's plots: the extremes of this many bins of steps per series


def plot_view(sc: Scenario, r: RunResult) -> RunResult:
    """A streamed run as its plots need it, in memory: per bin of steps the samples where the
    raw force, the filtered force or the head displacement of a pantograph (or an uplift series)
    is smallest or largest, and the first — so every peak is drawn and nothing grows with the run.
    The result's ``filtered`` holds the filtered force at those samples."""
    st = r.store
    nt, P, S = st.nt, len(r.force), st.series["uplift"][0]
    names = [streamed_filtered_force(r, J, sc.evaluation.cutoff_hz, sc.evaluation.filter) for J in range(P)]
    B = max(1, -(-nt // PLOT_BINS))
    step = B * max(1, chunk_steps() // B)
    keep = {k: [] for k in ("t", "x", "force", "z_head", "z_wire", "uplift", "filtered")}
    for a, b in st.chunks(step=step):
        rows = {"x": [st.read("x", J, a, b) for J in range(P)], "force": [st.read("force", J, a, b) for J in range(P)],
                "z_head": [st.read("z_head", J, a, b) for J in range(P)],
                "z_wire": [st.read("z_wire", J, a, b) for J in range(P)],
                "filtered": [st.read(names[J], J, a, b) for J in range(P)],
                "uplift": [st.read("uplift", k, a, b) for k in range(S)]}
        k = b - a
        nb = -(-k // B)
        idx = [np.arange(nb) * B]
        for v in rows["force"] + rows["filtered"] + rows["z_head"] + rows["uplift"]:
            w = np.full(nb * B, np.nan)
            w[:k] = v
            w = w.reshape(nb, B)
            ok = np.isfinite(w)
            if ok.any():
                idx += [np.arange(nb) * B + np.where(ok, w, np.inf).argmin(1),
                        np.arange(nb) * B + np.where(ok, w, -np.inf).argmax(1)]
        sel = np.unique(np.minimum(np.concatenate(idx), k - 1))
        keep["t"].append(st.read("t", 0, a, b)[sel])
        for name in ("x", "force", "z_head", "z_wire", "filtered", "uplift"):
            keep[name].append(np.array([v[sel] for v in rows[name]], float).reshape(len(rows[name]), len(sel)))
    cat = {k: np.concatenate(v, axis=-1) for k, v in keep.items()}
    view = RunResult(mode=r.mode, t=cat["t"], x=cat["x"], force=cat["force"], z_head=cat["z_head"],
                     z_wire=cat["z_wire"], uplift=cat["uplift"], support_x=r.support_x,
                     iterations=np.zeros(len(cat["t"]), int), wall_time=r.wall_time, details=r.details,
                     uplift_max=r.uplift_max)
    view.filtered = cat["filtered"]
    return view
