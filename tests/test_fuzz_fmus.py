"""A short run of the FMU fuzzer (scripts/fuzz_fmus.py): a few hundred random FMI call
sequences against ASan/UBSan builds of the catenary (section, line, moving-load kernel),
pantograph and car-body FMUs, FMI 2.0 and 3.0, in a C host with LeakSanitizer.  No crash, no
sanitizer report, no leak, no non-OK status without a log message, no non-finite Real read
with OK or Warning (any get; all outputs after every call that returned OK in Step Mode).
Every driver process runs under a timeout (killed if it overruns).  The sanitized builds are cached (FMU_FUZZ_CACHE, default in the system temp
directory) by the hash of what they are made from.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from fmu_helpers import load_script, require, require_libasan

fuzz_fmus = load_script("fuzz_fmus")

SEQUENCES = 480          # 60 per (model, FMI version): catenary, pantograph, catenary_line, catenary_kernel × FMI 2, 3
CARBODY_SEQUENCES = 120  # 60 per FMI version (about 2 s: a step of the car body costs little)


@pytest.fixture(scope="module")
def targets():
    require("cc")               # the test command installs both (a missing one fails, with the hint)
    require_libasan()
    return fuzz_fmus.build_targets(log=lambda *a: None)


def test_short_fuzz_run_finds_nothing(targets):
    targets = [t for t in targets if t.model != "carbody"]
    result = fuzz_fmus.fuzz(targets, SEQUENCES, seed=2026, batch=100, jobs=2, timeout=300, log=lambda *a: None)
    assert result.sequences == SEQUENCES
    assert result.calls > 20 * SEQUENCES
    # the sequences got into Step Mode, discarded steps and restored deserialized states
    assert result.counters["steps_ok"] > SEQUENCES
    assert result.counters["steps_discarded"] > 0
    assert result.counters["deserialized_restores_ok"] > 0
    assert result.counters["output_checks"] > SEQUENCES        # all outputs read after the OK calls
    assert not result.findings, "\n".join(f"{f.kind} {f.detail}\n  {f.replay()}" for f in result.findings)


@pytest.fixture(scope="module")
def carbody_run(targets):
    return fuzz_fmus.fuzz([t for t in targets if t.model == "carbody"], CARBODY_SEQUENCES, seed=2026, batch=60,
                          jobs=2, timeout=300, log=lambda *a: None)


def test_carbody_fuzz_run_sets_the_presets_and_steps(carbody_run):
    assert carbody_run.sequences == CARBODY_SEQUENCES
    assert carbody_run.calls > 20 * CARBODY_SEQUENCES
    # whole parameter presets set (the stability limits, the vehicle example), Step Mode reached
    assert carbody_run.counters["presets_set"] > CARBODY_SEQUENCES
    assert carbody_run.counters["steps_ok"] > CARBODY_SEQUENCES
    assert carbody_run.counters["deserialized_restores_ok"] > 0
    assert carbody_run.counters["output_checks"] > CARBODY_SEQUENCES


def test_carbody_fuzz_run_finds_nothing(carbody_run):
    assert not carbody_run.findings, "\n".join(f"{f.kind} {f.detail}\n  {f.replay()}" for f in carbody_run.findings)


def test_replay_prints_every_call(targets):
    target = next(t for t in targets if t.model == "catenary" and t.fmi == 3)
    output = fuzz_fmus.replay(target, 12345, timeout=120)
    assert "BEGIN seq=0 seed=12345" in output
    assert "  instantiate" in output and "    -> " in output
    assert "DONE sequences=1 findings=0" in output


def test_replay_runs_the_sequence_of_the_batch(targets):
    """A replay (one sequence from its seed, in a fresh process) makes the same calls as the
    sequence made in its batch, after other sequences (its length used to come from what the
    previous sequence left in the generator)."""
    target = next(t for t in targets if t.model == "pantograph" and t.fmi == 2)
    work = Path(tempfile.mkdtemp(prefix="fuzz-replay-test-"))
    try:
        _, _, batch = fuzz_fmus.run_batch(target, 77, 0, 4, work, 120, verbose=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sections = batch.split("BEGIN ")[1:]
    last = sections[-1]
    seed = int(last.split("seed=")[1].split()[0])
    replayed = fuzz_fmus.replay(target, seed, timeout=120).split("BEGIN ")[1]
    calls = last.split("DONE ")[0].splitlines()[1:]
    assert len(calls) > 5
    assert replayed.split("DONE ")[0].splitlines()[1:] == calls


def test_carbody_presets_straddle_the_stability_limit():
    """The car body's presets put the stiffness just below, at and above Newmark's limit
    k <= m / (h^2 (gamma/2 - beta)); for Fox-Goodwin (1/12, 1/2) at the vehicle example's 2 ms
    and 30 t that is 6 m/h^2 = 4.5e10 N/m (computed here independently)."""
    presets = dict(fuzz_fmus.carbody_presets())
    limit = 6.0 * 30000.0 / 0.002 ** 2
    assert presets["vehicle_example"]["internal_step"] == 0.002
    assert presets["fox_goodwin_below_limit"]["stiffness"] < limit
    assert presets["fox_goodwin_at_limit"]["stiffness"] == pytest.approx(limit, rel=1e-15)
    assert presets["fox_goodwin_above_limit"]["stiffness"] > limit
    assert presets["fox_goodwin_above_limit"]["stiffness"] == pytest.approx(limit, rel=2e-6)
