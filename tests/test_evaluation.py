"""EN 50318 evaluation (evaluation.statistics) on synthetic signals with known answers."""
from pathlib import Path

import numpy as np
import pytest

from evaluation.en50318 import EN50318_RANGES, PAPER_TABLE2
from evaluation.statistics import FILTERS, central_window, contact_statistics, lowpass, max_uplift_at_supports

DT = 1e-3


def _passage(force_fn, speed=300 / 3.6, length=600.0):
    t = np.arange(0.0, length / speed, DT)
    x = speed * t
    return t, x, force_fn(t)


def test_sine_statistics():
    """F = 120 + A sin(2π f t) with f well below the cut-off: σ = A/√2, mean 120."""
    A, f = 30.0, 2.0
    t, x, F = _passage(lambda t: 120 + A * np.sin(2 * np.pi * f * t))
    period_len = 300 / 3.6 / f                     # 41.7 m per period: window = 3 whole periods
    win = (240.0, 240.0 + 3 * period_len)
    s = contact_statistics("p", t, x, F, win)
    # 2e-3 relative: the window holds 3 periods ± one sample; 2 Hz is passed with |H|² = 1 − 4e-11
    assert s.mean_force_N == pytest.approx(120.0, abs=0.05)
    assert s.std_force_N == pytest.approx(A / np.sqrt(2), rel=2e-3)
    # the statistical extremes of the known signal: 120 ± 3 A/√2 (tolerances as above, ×3 on σ)
    assert s.stat_max_N == pytest.approx(120.0 + 3 * A / np.sqrt(2), abs=0.05 + 3 * 2e-3 * A / np.sqrt(2))
    assert s.stat_min_N == pytest.approx(120.0 - 3 * A / np.sqrt(2), abs=0.05 + 3 * 2e-3 * A / np.sqrt(2))
    assert s.max_force_N == pytest.approx(150.0, abs=0.01)   # sampled peak: 1 ms of a 2 Hz sine
    assert s.min_force_N == pytest.approx(90.0, abs=0.01)
    assert s.loss_of_contact_percent == 0.0
    assert s.n_samples == int(np.sum((x >= win[0]) & (x <= win[1])))


def test_loss_of_contact_percentage_from_raw_zeros():
    t, x, F = _passage(lambda t: np.full_like(t, 100.0))
    win = (240.0, 360.0)
    w = np.flatnonzero((x >= win[0]) & (x <= win[1]))
    F[w[:37]] = 0.0                                # 37 samples of lost contact in the window
    F[:50] = 0.0                                   # outside the window: not counted
    s = contact_statistics("p", t, x, F, win)
    assert s.loss_of_contact_percent == pytest.approx(100 * 37 / len(w), rel=1e-12)


def test_nan_off_section_is_ignored():
    """Before the pantograph enters and after it leaves the force is NaN: only the on-line
    segment is filtered, the statistics are finite."""
    t, x, F = _passage(lambda t: 110 + 0 * t)
    F[:300] = np.nan; F[-300:] = np.nan
    s = contact_statistics("p", t, x, F, (240.0, 360.0))
    assert s.mean_force_N == pytest.approx(110.0, abs=1e-9) and s.std_force_N < 1e-9


@pytest.mark.parametrize("kind,order,passes", [("butter4-zero-phase", 4, 2), ("butter2-zero-phase", 2, 2),
                                               ("butter4-causal", 4, 1)])
def test_filter_attenuation(kind, order, passes):
    """Steady-state gain at 10/20/40 Hz of a digital Butterworth (bilinear transform, fs = 1 kHz):
    |H|² = 1/(1 + (tan(πf/fs)/tan(πfc/fs))^{2n}) per pass."""
    fc = 20.0
    t = np.arange(0, 20.0, DT)
    for f in (10.0, 20.0, 40.0):
        y = lowpass(np.sin(2 * np.pi * f * t), DT, fc, kind)
        mid = slice(len(t) // 4, 3 * len(t) // 4)   # away from the start-up / ends
        gain = np.sqrt(2) * np.std(y[mid])
        # (the analog (f/fc) formula would be 3 % off at 40 Hz: frequency warping)
        ratio = np.tan(np.pi * f * DT) / np.tan(np.pi * fc * DT)
        expect = (1 + ratio ** (2 * order)) ** (-passes / 2)
        # 1e-6: whole periods of a steady sine in the middle of a 20 s record
        assert gain == pytest.approx(expect, rel=1e-6), (kind, f)
    if kind == "butter4-zero-phase":               # the default: −6 dB at 20 Hz, −48 dB at 40 Hz
        g = lambda f: np.sqrt(2) * np.std(lowpass(np.sin(2 * np.pi * f * t), DT, fc, kind)[5000:15000])
        assert 20 * np.log10(g(20.0)) == pytest.approx(-6.02, abs=0.05)
        assert 20 * np.log10(g(40.0)) < -47.0
        assert g(10.0) > 0.99


def test_default_filter_is_zero_phase():
    t = np.arange(0, 10.0, DT)
    x = np.sin(2 * np.pi * 5 * t)
    y = lowpass(x, DT)
    mid = slice(2000, 8000)
    lag = np.argmax(np.correlate(y[mid], x[mid], "full")) - (len(x[mid]) - 1)
    assert lag == 0


def test_brickwall_and_none():
    t = np.arange(0, 10.0, DT)                     # 10 s: 10, 20.1 and 40 Hz fall on bins
    x = np.sin(2 * np.pi * 10 * t) + np.sin(2 * np.pi * 40 * t) + 5.0
    y = lowpass(x, DT, 20.0, "fft-brickwall")
    assert np.allclose(y, np.sin(2 * np.pi * 10 * t) + 5.0, atol=1e-9)   # exact on FFT bins
    assert np.array_equal(lowpass(x, DT, 20.0, "none"), x)
    assert set(FILTERS) == {"butter4-zero-phase", "butter2-zero-phase", "butter4-causal",
                            "fft-brickwall", "none"}


def test_window_selection():
    xs = [60.0 * i for i in range(11)]
    assert central_window(xs) == (240.0, 360.0)                 # spans 5-6 of 10
    assert central_window(xs[:6]) == (60.0, 180.0)              # 5 spans: spans 2-3
    assert central_window(xs, n_central=4) == (180.0, 420.0)
    t, x, F = _passage(lambda t: np.where(t * 300 / 3.6 < 300.0, 100.0, 140.0))
    s = contact_statistics("p", t, x, F, (240.0, 300.0 - 5.0))   # window before the step only
    assert s.mean_force_N == pytest.approx(100.0, abs=0.5)
    with pytest.raises(ValueError, match="fewer than 10 samples"):
        contact_statistics("p", t, x, F, (240.0, 240.5))


def test_uplift_only_at_supports_in_window():
    support_x = np.array([60.0 * i for i in range(1, 10)])
    up = np.zeros((9, 100))
    up[3, 40] = 0.050                  # support at 240 m (window edge): counted
    up[5, 50] = 0.060                  # support at 360 m (edge): counted
    up[6, 60] = 0.090                  # 420 m: outside
    assert max_uplift_at_supports(support_x, up, (240.0, 360.0)) == pytest.approx(0.060)
    with pytest.raises(ValueError, match="no support"):
        max_uplift_at_supports(support_x, up, (245.0, 290.0))


REFERENCE_DATA = Path(__file__).resolve().parents[1] / "docs" / "reference-data.md"
# The reference document's row labels (§4 and §5.2) and the summary keys they are.
DOC_LABELS = {
    "mean contact force Fm [N]": "mean_force_N", "standard deviation σ [N]": "std_force_N",
    "statistical maximum Fm + 3σ [N]": "stat_max_N", "statistical minimum Fm − 3σ [N]": "stat_min_N",
    "actual maximum [N]": "max_force_N", "actual minimum [N]": "min_force_N",
    "maximum uplift at a support [mm]": "max_uplift_at_support_mm", "loss of contact [%]": "loss_of_contact_percent",
}


def _doc_number(text: str) -> float:
    return float(text.strip().replace("−", "-"))


def _doc_range(text: str) -> tuple[float, float]:
    """'110 to 120', '−5 to 20' or a single value ('0')."""
    parts = text.split(" to ")
    return (_doc_number(parts[0]), _doc_number(parts[-1]))


def doc_table(heading: str) -> list[list[str]]:
    """The first markdown table after `heading` in docs/reference-data.md, as rows of cells (the
    header and the |---| line dropped)."""
    text = REFERENCE_DATA.read_text()
    lines = text[text.index(heading):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def test_en50318_ranges_are_the_reference_documents():
    """evaluation/en50318.py's ranges equal docs/reference-data.md §4's table, read from the doc."""
    rows = doc_table("## 4. EN 50318 acceptance ranges")
    documented = {DOC_LABELS[label]: {250: _doc_range(r250), 300: _doc_range(r300)} for label, r250, r300 in rows}
    assert documented == EN50318_RANGES
    for key, by_speed in EN50318_RANGES.items():
        for speed, (lo, hi) in by_speed.items():
            assert lo <= hi


def test_paper_table2_is_the_reference_documents():
    """PAPER_TABLE2 equals the paper's results in docs/reference-data.md §5.2, whose limits are the
    standard's 300 km/h ranges (§4), and whose 'inside?' column is what the limits say."""
    rows = doc_table("### 5.2 Table 2: results at 300 km/h")
    assert len(rows) == len(PAPER_TABLE2)
    for label, result, limits, inside in rows:
        key = DOC_LABELS[label]
        assert PAPER_TABLE2[key] == _doc_number(result), key
        lo, hi = _doc_range(limits.replace(" (min to max)", ""))
        assert (lo, hi) == EN50318_RANGES[key][300], key
        assert inside.startswith("yes") == (lo <= PAPER_TABLE2[key] <= hi), (key, inside)
    # the paper's own Table 2: Fm ± 3σ as printed (0.2 N: Fm and σ are rounded to 0.1 N, 3σ to 0.15)
    assert PAPER_TABLE2["mean_force_N"] + 3 * PAPER_TABLE2["std_force_N"] == pytest.approx(
        PAPER_TABLE2["stat_max_N"], abs=0.2)
    assert PAPER_TABLE2["mean_force_N"] - 3 * PAPER_TABLE2["std_force_N"] == pytest.approx(
        PAPER_TABLE2["stat_min_N"], abs=0.2)
