"""The run plots hide nothing silently (issue 24, item 5): a contact force beyond the plotted
y-range (the spike where the head runs into the anchored end: ≈ 900 N against an axis up to
≈ 500 N) is marked with its value and position; the uplift plot names every support (a legend
entry and a label at each curve's peak) or, beyond MAX_NAMED_SUPPORTS, none (a colour bar of
the support position).  In-process, on synthetic series through scenarios.plots.plot_run."""
from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.figure  # noqa: E402

from scenarios import plots  # noqa: E402
from scenarios.scenario import load_scenario, scenario_path  # noqa: E402


@pytest.fixture
def figures(monkeypatch):
    """The figures plot_run saves, kept for inspection (savefig still writes the file)."""
    saved = {}
    original = matplotlib.figure.Figure.savefig

    def keep(self, fname, *a, **k):
        saved[str(fname).rsplit("/", 1)[-1]] = self
        return original(self, fname, *a, **k)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return saved


def _run(sc, n_supports: int, spike_N: float):
    """A run-like result: 100 N ± 30 N at 5 Hz along the line and a spike at its far end."""
    t = np.arange(0.0, 7.2, 0.002)
    x = 83.33 * t
    force = 100.0 + 30.0 * np.sin(2 * np.pi * 5.0 * t)
    force[-3:] = spike_N
    support_x = np.linspace(60.0, 540.0, n_supports)
    uplift = np.array([0.05 * np.exp(-((t - s / 83.33) / 0.1) ** 2) for s in support_x])
    return SimpleNamespace(t=t, x=[x], force=[force], z_head=[0.05 + 0 * t], uplift=uplift,
                           support_x=support_x, filtered=None, store=None)


def _texts(ax):
    return [t.get_text() for t in ax.texts]


def test_a_force_beyond_the_axis_is_marked_with_its_value_and_position(tmp_path, figures):
    sc = load_scenario(scenario_path("en50318_300"))
    r = _run(sc, 9, 926.0)
    plots.plot_run(tmp_path, sc, r)
    ax = figures["contact_force_pantograph.png"].axes[0]
    lo, hi = ax.get_ylim()
    assert hi < 926.0                                  # the bulk keeps its scale ...
    marks = [t for t in _texts(ax) if "off the axis" in t]
    x_end = r.x[0][-3]                                 # the first of the spike's samples
    assert f"raw max 926 N at x = {x_end:.1f} m (off the axis)" in marks, marks   # ... and the spike is said
    assert any(t.startswith("low-pass 20 Hz max ") for t in marks), marks


def test_nothing_is_marked_when_everything_is_on_the_axis(tmp_path, figures):
    sc = load_scenario(scenario_path("en50318_300"))
    plots.plot_run(tmp_path, sc, _run(sc, 9, 130.0))
    assert not [t for t in _texts(figures["contact_force_pantograph.png"].axes[0]) if "off the axis" in t]


def test_mark_clipped_marks_both_edges():
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    ax.set_ylim(0.0, 10.0)
    texts = plots.mark_clipped(ax, np.array([1.0, 2.0, 3.0]), {"F": np.array([-4.0, 5.0, 12.0])})
    plt.close(fig)
    assert texts == ["F max 12 N at x = 3.0 m (off the axis)", "F min -4 N at x = 1.0 m (off the axis)"]


def test_the_uplift_plot_names_every_support(tmp_path, figures):
    sc = load_scenario(scenario_path("en50318_300"))
    r = _run(sc, 9, 130.0)
    plots.plot_run(tmp_path, sc, r)
    ax = figures["uplift_at_supports.png"].axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [f"support {k + 1} (x = {x:g} m)" for k, x in enumerate(r.support_x)]
    assert sorted(_texts(ax), key=int) == [str(k + 1) for k in range(9)]     # a label at each peak


def test_too_many_supports_to_name_get_a_colour_bar_and_no_names(tmp_path, figures):
    sc = load_scenario(scenario_path("en50318_300"))
    plots.plot_run(tmp_path, sc, _run(sc, plots.MAX_NAMED_SUPPORTS + 1, 130.0))
    fig = figures["uplift_at_supports.png"]
    ax = fig.axes[0]
    assert ax.get_legend() is None and not _texts(ax)
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "support position [m]"
