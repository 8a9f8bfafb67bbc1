"""evaluation.filters applies scipy.signal's Butterworth design without importing scipy.signal
on a warm run; it must give scipy.signal's results bit for bit (the summaries of every
bundled scenario stay identical), and its design cache must survive a damaged file."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from evaluation import filters
from evaluation.statistics import lowpass


@pytest.fixture()
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(tmp_path))
    monkeypatch.setattr(filters, "_DESIGNS", {})
    return tmp_path


SIGNALS = [
    ("contact-force-like", lambda rng, n: 120 + 35 * np.sin(np.arange(n) * 0.009) + rng.normal(0, 10, n)),
    ("white noise", lambda rng, n: rng.normal(0, 1, n)),
    ("steps", lambda rng, n: np.repeat(rng.uniform(-1e3, 1e3, n // 50 + 1), 50)[:n]),
    ("tiny", lambda rng, n: rng.normal(0, 1e-300, n)),
]


@pytest.mark.parametrize("name,make", SIGNALS)
@pytest.mark.parametrize("order,cutoff,fs", [(4, 20.0, 1000.0), (2, 20.0, 1000.0), (4, 20.0, 2000.0),
                                             (4, 10.0, 4000.0), (4, 200.0, 1000.0)])
def test_bit_identical_to_scipy_signal(fresh_cache, name, make, order, cutoff, fs):
    rng = np.random.default_rng(order * 1000 + int(cutoff))
    for n in (16, 17, 100, 7201):
        x = make(rng, n)
        sos = signal.butter(order, cutoff, btype="low", fs=fs, output="sos")
        want = signal.sosfiltfilt(sos, x)
        s, zi = filters.butterworth(order, cutoff, fs)
        assert np.array_equal(filters.zero_phase(s, zi, x), want), (name, n)
        want_c = signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x[0])[0]
        assert np.array_equal(filters.causal(s, zi, x), want_c), (name, n)


def test_lowpass_kinds_equal_scipy(fresh_cache):
    x = np.random.default_rng(3).normal(100, 30, 5000)
    sos4 = signal.butter(4, 20.0, btype="low", fs=1000.0, output="sos")
    sos2 = signal.butter(2, 20.0, btype="low", fs=1000.0, output="sos")
    assert np.array_equal(lowpass(x, 1e-3, 20.0, "butter4-zero-phase"), signal.sosfiltfilt(sos4, x))
    assert np.array_equal(lowpass(x, 1e-3, 20.0, "butter2-zero-phase"), signal.sosfiltfilt(sos2, x))
    assert np.array_equal(lowpass(x, 1e-3, 20.0, "butter4-causal"),
                          signal.sosfilt(sos4, x, zi=signal.sosfilt_zi(sos4) * x[0])[0])


def test_design_is_cached_and_a_damaged_file_is_designed_again(fresh_cache):
    s, zi = filters.butterworth(4, 20.0, 1000.0)
    files = list((fresh_cache / "filters").glob("*.json"))
    assert len(files) == 1
    data = json.loads(files[0].read_text())
    assert tuple(map(tuple, data["sos"])) == s and tuple(map(tuple, data["zi"])) == zi
    filters._DESIGNS.clear()
    assert filters.butterworth(4, 20.0, 1000.0) == (s, zi)         # read back exactly
    for damaged in ("{not json", json.dumps({"sos": [[1, 2]], "zi": []}), ""):
        files[0].write_text(damaged)
        filters._DESIGNS.clear()
        assert filters.butterworth(4, 20.0, 1000.0) == (s, zi)
        assert json.loads(files[0].read_text())["sos"] == data["sos"]   # and rewritten whole


def test_unwritable_cache_still_filters(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(blocker / "cache"))   # cannot be made, even as root
    monkeypatch.setattr(filters, "_DESIGNS", {})
    x = np.random.default_rng(5).normal(0, 1, 300)
    s, zi = filters.butterworth(4, 20.0, 1000.0)
    sos = signal.butter(4, 20.0, btype="low", fs=1000.0, output="sos")
    assert np.array_equal(filters.zero_phase(s, zi, x), signal.sosfiltfilt(sos, x))
    assert list(tmp_path.iterdir()) == [blocker]


def test_too_short_signal_is_a_clear_error(fresh_cache):
    s, zi = filters.butterworth(4, 20.0, 1000.0)
    with pytest.raises(ValueError, match="longer than 15 samples"):
        filters.zero_phase(s, zi, np.ones(15))
