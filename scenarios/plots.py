"""PNG plots of a run: contact force vs position (window marked), uplift at the supports,
head displacement — per pantograph."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path) -> Path:
    """Render ``fig`` to ``path`` (110 dpi) and close it.  Long paths are drawn in pieces of
    2 000 vertices (``agg.path.chunksize``): Agg's rasteriser holds a cell per pixel a path
    crosses, and a force series of tens of thousands of samples zigzagging over the axis took
    +38 MB for one figure (+5.6 MB in pieces) — a memory that grew with the line's length."""
    import matplotlib
    with matplotlib.rc_context({"agg.path.chunksize": 2000}):
        fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


MAX_SECTION_TICKS = 25         # x ticks at section starts on a line's force plot
MAX_NAMED_SUPPORTS = 12      # the uplift plot names each support up to this many (legend + peak labels)


def mark_clipped(ax, x, series: dict) -> list[str]:
    """Mark each series' extreme that lies beyond the axis' y-range: an arrow at the edge, with
    the value and the position (a spike cut off silently would hide it).  Returns the texts."""
    lo, hi = ax.get_ylim()
    texts = []
    for label, y in series.items():
        y = np.asarray(y, dtype=float)
        ok = np.isfinite(y)
        if not ok.any():
            continue
        for pick, edge, beyond, word in ((np.nanargmax, hi, np.nanmax(y) > hi, "max"),
                                         (np.nanargmin, lo, np.nanmin(y) < lo, "min")):
            if not beyond:
                continue
            i = int(pick(np.where(ok, y, np.nan)))
            text = f"{label} {word} {y[i]:.0f} N at x = {x[i]:.1f} m (off the axis)"
            up = edge == hi          # the text in the axes' empty band beside that edge, an arrow to the point
            row = sum(1 for t in texts if (" max " in t) == up)
            ax.annotate(text, xy=(x[i], edge), xycoords="data",
                        xytext=(0.93, 0.95 - 0.08 * row if up else 0.05 + 0.08 * row), textcoords="axes fraction",
                        ha="right", va="top" if up else "bottom", fontsize=8, color="C3",
                        arrowprops={"arrowstyle": "->", "color": "C3", "lw": 0.8}, annotation_clip=False)
            texts.append(text)
    return texts


def plot_run(out_dir: Path, sc, r) -> list[Path]:
    """The PNGs of run ``r`` of scenario ``sc`` into ``out_dir``; returns their paths."""
    from evaluation.statistics import filtered_force
    from simulation.case import evaluation_window
    plt = _plt()
    out_dir = Path(out_dir)
    name, window, span_edges = sc.name, evaluation_window(sc), sc.catenary.support_positions()
    from simulation.case import is_line, line_design
    if is_line(sc):
        # a tick per tensioning section, at most MAX_SECTION_TICKS of them (every k-th section's
        # start): each tick costs ~0.17 MB when drawn, a 600 km line has 500 sections
        windows = line_design(sc).section_windows()
        starts = [w[0] for w in windows] + [windows[-1][1]]
        span_edges = starts[::max(1, -(-len(starts) // MAX_SECTION_TICKS))]
    cutoff_hz = sc.evaluation.cutoff_hz
    full = r
    if getattr(r, "store", None) is not None:   # a long run on disk: its envelope (simulation.summary)
        from simulation.summary import plot_view
        r = plot_view(sc, r)
    t, x, force, z_head, uplift, support_x = r.t, r.x, r.force, r.z_head, r.uplift, r.support_x
    files = []
    for J, p in enumerate(sc.pantographs):
        n = p.design.name
        on = np.isfinite(force[J])
        fig, ax = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
        idx = np.flatnonzero(on)
        seg = slice(idx[0], idx[-1] + 1)
        ax[0].plot(x[J][seg], force[J][seg], lw=0.5, color="0.6", label="raw")
        filt = (r.filtered[J] if getattr(r, "filtered", None) is not None
                else filtered_force(t, force[J], cutoff_hz, sc.evaluation.filter))[seg]
        ax[0].plot(x[J][seg], filt, lw=1.2, label=f"low-pass {cutoff_hz:g} Hz")
        ax[0].set_ylabel("contact force [N]")
        # the head running into the anchored end makes a spike that would flatten the plot: the
        # axis shows the bulk of the filtered force and every series beyond it is marked
        lo_f, hi_f = np.percentile(filt, [0.2, 99.8])
        ax[0].set_ylim(min(0.0, lo_f) - 20.0, hi_f + 0.3 * (hi_f - lo_f))
        mark_clipped(ax[0], x[J][seg], {"raw": force[J][seg], f"low-pass {cutoff_hz:g} Hz": filt})
        ax[1].plot(x[J][seg], 1e3 * z_head[J][seg], lw=1.0)
        ax[1].set_ylabel("head displacement [mm]")
        ax[1].set_xlabel("pantograph position [m]")
        for a in ax:
            a.axvspan(window[0], window[1], color="C2", alpha=0.12, label="evaluation window")
            if span_edges is not None:
                a.set_xticks(span_edges, minor=False)
            a.grid(True, alpha=0.5)
        ax[0].legend(loc="upper left", fontsize=8)
        ax[0].set_title(f"{name}: {n}")
        fig.tight_layout()
        f = out_dir / f"contact_force_{n}.png"
        files.append(save_figure(fig, f))
    fig, ax = plt.subplots(figsize=(11, 4))
    n_sup = uplift.shape[0]
    named = n_sup <= MAX_NAMED_SUPPORTS          # else too many to name: coloured by position, a colour bar
    cmap = plt.get_cmap("viridis")
    span_x = (min(support_x), max(support_x)) if n_sup else (0.0, 1.0)
    for k in range(n_sup):
        inwin = window[0] - 1e-9 <= support_x[k] <= window[1] + 1e-9
        u = 1e3 * np.asarray(uplift[k])
        colour = f"C{k % 10}" if named else cmap((support_x[k] - span_x[0]) / max(span_x[1] - span_x[0], 1e-12))
        ax.plot(t, u, lw=1.6 if inwin else 0.7, color=colour,
                label=f"support {k + 1} (x = {support_x[k]:g} m)" if named else None)
        if named and np.isfinite(u).any():       # the curve's number at its peak: which curve is which
            i = int(np.nanargmax(u))
            ax.annotate(str(k + 1), (t[i], u[i]), textcoords="offset points", xytext=(0, 3), ha="center",
                        fontsize=8, color=colour, fontweight="bold" if inwin else "normal")
    ax.set_xlabel("time [s]"); ax.set_ylabel("contact-wire uplift at steady arm [mm]")
    ax.set_title(f"{name}: uplift at the {n_sup} supports (bold: inside the evaluation window)")
    ax.grid(True, alpha=0.5)
    if named and n_sup:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
        ax.margins(y=0.08)                       # room for the peak labels
    elif n_sup:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(*span_x))
        fig.colorbar(sm, ax=ax, pad=0.01).set_label("support position [m]")
    fig.tight_layout()
    f = out_dir / "uplift_at_supports.png"
    files.append(save_figure(fig, f))
    if is_line(sc):
        files.append(plot_line_std(out_dir, sc, full))
        if getattr(full, "force_split", None) is not None:
            files.append(plot_overlaps(out_dir, sc, full))
    return files


MAX_OVERLAP_PANELS = 12


def plot_overlaps(out_dir: Path, sc, r) -> Path:
    """The contact force through each overlap (issue 22 item 4; at most ``MAX_OVERLAP_PANELS``,
    the first ones): per pantograph the raw and filtered force and the part each wire carries,
    the overlap shaded and its crossing point marked."""
    from evaluation.statistics import filtered_force
    from simulation.case import line_design
    plt = _plt()
    ovs = line_design(sc).overlaps()[:MAX_OVERLAP_PANELS]
    P = len(sc.pantographs)
    fig, axes = plt.subplots(len(ovs), P, figsize=(5.5 * P + 1.0, 2.8 * len(ovs) + 0.6), squeeze=False)
    for J, p in enumerate(sc.pantographs):
        x, F, S = np.asarray(r.x[J]), np.asarray(r.force[J]), np.asarray(r.force_split[J])
        filt = filtered_force(r.t, F, sc.evaluation.cutoff_hz, sc.evaluation.filter)
        for i, o in enumerate(ovs):
            ax = axes[i, J]
            pad = 0.5 * (o.end - o.start)
            sel = (x >= o.start - pad) & (x <= o.end + pad) & np.isfinite(F)
            ax.plot(x[sel], F[sel], lw=0.5, color="0.6", label="raw")
            ax.plot(x[sel], filt[sel], lw=1.2, color="C0", label=f"low-pass {sc.evaluation.cutoff_hz:g} Hz")
            # each wire's part: inside the overlap as shared, before it the leaving wire carries all
            # and after it the entering one
            inside = (x >= o.start) & (x <= o.end)
            leaving = np.where(inside, F - S, np.where(x < o.start, F, 0.0))
            entering = np.where(inside, S, np.where(x > o.end, F, 0.0))
            ax.plot(x[sel], leaving[sel], lw=0.8, color="C1", label=f"on section {o.left + 1}'s wire")
            ax.plot(x[sel], entering[sel], lw=0.8, color="C3", label=f"on section {o.left + 2}'s wire")
            ax.axvspan(o.start, o.end, color="C2", alpha=0.10)
            ax.axvline(o.crossing, color="k", lw=0.6, ls="--")
            ax.set_title(f"{p.design.name}: overlap {o.left + 1} ({o.start:g}–{o.end:g} m, crossing "
                         f"{o.crossing:g} m)", fontsize=9)
            ax.set_ylabel("force [N]")
            ax.grid(True, alpha=0.5)
            if i == 0:
                ax.legend(fontsize=7, loc="upper left")
        axes[-1, J].set_xlabel("pantograph position [m]")
    fig.tight_layout()
    return save_figure(fig, Path(out_dir) / "contact_force_overlaps.png")


def plot_line_std(out_dir: Path, sc, r, summary_line: dict | None = None) -> Path:
    """σ of the filtered contact force in every two-span window along a line, per
    pantograph, with the section joins marked (issue 12)."""
    from simulation.summary import line_summary
    plt = _plt()
    ln = summary_line or line_summary(sc, r)["line"]
    along = ln["two_span_std_along_line"]
    fig, ax = plt.subplots(figsize=(11, 4))
    for p in sc.pantographs:
        sig = np.array([np.nan if v is None else v for v in along[f"{p.design.name}_std_force_N"]])
        ax.plot(np.asarray(along["x_m"]) / 1e3, sig, lw=1.0, label=p.design.name)
    for row in ln["per_section"][1:]:
        ax.axvline(row["window_m"][0] / 1e3, color="0.8", lw=0.6)
    ax.set_xlabel("centre of the two-span window [km] (grey: section joins)")
    ax.set_ylabel("σ of the filtered contact force [N]")
    ax.set_title(f"{sc.name}: σ along the line ({ln['sections']} sections, {ln['spans']} spans)")
    ax.grid(True, alpha=0.5); ax.legend(fontsize=8, loc="upper right")   # ("best" is slow, and says so, on long lines)
    fig.tight_layout()
    f = Path(out_dir) / "std_along_line.png"
    return save_figure(fig, f)
