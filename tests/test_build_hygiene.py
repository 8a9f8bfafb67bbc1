"""A build writes only where it is told: nothing in the folder it runs in (issue 24: zig cc
``-target …-macos --version``, run for the object cache's compiler identity, wrote an empty
``a.o`` into the current folder — the repository during the suite, a user's folder during
``build-fmus --platforms all``)."""
from __future__ import annotations

import os
import subprocess
import sys


def test_a_macos_build_leaves_nothing_in_the_current_folder(tmp_path):
    """(Without zig the build fails with its install hint: a missing tool is a failure.)"""
    work = tmp_path / "cwd"
    work.mkdir()
    out, cache = tmp_path / "out", tmp_path / "cache"
    code = ("import sys\n"
            "from fmu_builder.build import build_fmu\n"
            "print(build_fmu('carbody', sys.argv[1], 2, platforms=['x86_64-darwin']))\n")
    env = {**os.environ, "CATENARY_COSIM_CACHE": str(cache)}
    p = subprocess.run([sys.executable, "-c", code, str(out)], cwd=work, env=env, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert (out / "carbody_fmi2.fmu").is_file()
    assert sorted(os.listdir(work)) == []
