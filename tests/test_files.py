"""numerics.files: a file is written whole or not at all, with the mode open() would give it.

Every writer of results, cache entries and packages goes through these two functions
(sweeps/results.py, evaluation/filters.py, cosim/ssp.py, fmu_builder/cache.py, objects.py).
"""
from __future__ import annotations

import os
import stat

import pytest

from numerics.files import atomic_path, atomic_write


def plain_mode(tmp_path) -> int:
    p = tmp_path / "plain"
    p.write_text("x")
    return stat.S_IMODE(p.stat().st_mode)


@pytest.mark.parametrize("data", ["text ü\n", b"\x00\xffbytes"])
def test_writes_and_replaces_with_the_plain_mode(tmp_path, data):
    target = tmp_path / "sub" / "out.dat"          # the folder is made
    atomic_write(target, "old")
    atomic_write(target, data)
    assert (target.read_bytes() if isinstance(data, bytes) else target.read_text()) == data
    assert stat.S_IMODE(target.stat().st_mode) == plain_mode(tmp_path)
    assert os.listdir(target.parent) == ["out.dat"]


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "results.csv"
    atomic_write(target, "old,content\n")

    def half_then_fail(fh):
        fh.write("new,")
        raise RuntimeError("interrupted")
    with pytest.raises(RuntimeError, match="interrupted"):
        atomic_write(target, writer=half_then_fail)
    assert target.read_text() == "old,content\n"
    assert os.listdir(tmp_path) == ["results.csv"]


def test_path_filler(tmp_path):
    target = tmp_path / "system.ssp"
    atomic_path(target, lambda p: p.write_bytes(b"PK whole"))
    assert target.read_bytes() == b"PK whole"
    assert stat.S_IMODE(target.stat().st_mode) == plain_mode(tmp_path)

    def fail(p):
        p.write_bytes(b"PK ha")
        raise OSError("disk full")
    with pytest.raises(OSError, match="disk full"):
        atomic_path(target, fail)
    assert target.read_bytes() == b"PK whole"
    assert sorted(os.listdir(tmp_path)) == ["plain", "system.ssp"]
