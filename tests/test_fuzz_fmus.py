"""A short run of the FMU fuzzer (scripts/fuzz_fmus.py): a few hundred random FMI call
sequences against ASan/UBSan builds of both FMUs, FMI 2.0 and 3.0, in a C host with
LeakSanitizer.  No crash, no sanitizer report, no leak, no non-OK status without a log
message, no non-finite output.  Every driver process runs under a timeout (killed if it
overruns).  The sanitized builds are cached (FMU_FUZZ_CACHE, default in the system temp
directory) by the hash of what they are made from.
"""
from __future__ import annotations

import pytest
from fmu_helpers import load_script, require, require_libasan

fuzz_fmus = load_script("fuzz_fmus")

SEQUENCES = 480          # 60 per (model, FMI version): catenary, pantograph, catenary_line, catenary_kernel × FMI 2, 3


@pytest.fixture(scope="module")
def targets():
    require("cc")               # the test command installs both (a missing one fails, with the hint)
    require_libasan()
    return fuzz_fmus.build_targets(log=lambda *a: None)


def test_short_fuzz_run_finds_nothing(targets):
    result = fuzz_fmus.fuzz(targets, SEQUENCES, seed=2026, batch=100, jobs=2, timeout=300, log=lambda *a: None)
    assert result.sequences == SEQUENCES
    assert result.calls > 20 * SEQUENCES
    # the sequences got into Step Mode, discarded steps and restored deserialized states
    assert result.counters["steps_ok"] > SEQUENCES
    assert result.counters["steps_discarded"] > 0
    assert result.counters["deserialized_restores_ok"] > 0
    assert not result.findings, "\n".join(f"{f.kind} {f.detail}\n  {f.replay()}" for f in result.findings)


def test_replay_prints_every_call(targets):
    target = next(t for t in targets if t.model == "catenary" and t.fmi == 3)
    output = fuzz_fmus.replay(target, 12345, timeout=120)
    assert "BEGIN seq=0 seed=12345" in output
    assert "  instantiate" in output and "    -> " in output
    assert "DONE sequences=1 findings=0" in output
