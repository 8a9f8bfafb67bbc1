"""Fuzz the catenary, pantograph and car-body FMUs (FMI 2.0 and 3.0) under AddressSanitizer +
UBSan + LeakSanitizer.

Builds sanitized FMUs (cached by the hash of everything they are made from), compiles the C
fuzzer host fmu_src/tests/fmu_fuzz_driver.c once per FMI version, and runs random FMI call
sequences in batches of separate processes.  Each sequence has a seed derived from
(--seed, its index); any crash, sanitizer report, leak, hang, non-OK status without a log
message, or non-finite Real read with OK or Warning (any get, and every output after each
call that returned OK or Warning in Step Mode) is reported with that seed and a replay command:

    python3 scripts/fuzz_fmus.py --sequences 10000 --seed 1
    python3 scripts/fuzz_fmus.py --replay catenary 2 <sequence seed>     # one sequence, every call

--sequences is the total, shared evenly by the selected (model, FMI version) pairs.
Exit status 0 if nothing was found, 1 otherwise.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DRIVER_SOURCE = ROOT / "fmu_src" / "tests" / "fmu_fuzz_driver.c"
# catenary_line: the catenary FMU of a line; catenary_kernel: with the moving-load kernel;
# carbody: the vehicle of examples/vehicle/ (new names go last: a target's seeds follow its index)
MODELS = ("catenary", "pantograph", "catenary_line", "catenary_kernel", "carbody")
VERSIONS = (2, 3)
RESOURCE = "catenary_system.txt"
LINE_RESOURCE = "catenary_windows.txt"


def _spec_name(model: str) -> str:
    return "catenary" if model in ("catenary_line", "catenary_kernel") else model
SANITIZER_ENV = {
    # halt on the first report; an absurd allocation request (beyond ASan's maximum, e.g.
    # a size taken from a corrupt resource or ftell of a directory) is a report too
    "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1:allocator_may_return_null=0:"
                    "detect_stack_use_after_return=1:check_initialization_order=1",
    "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
    # the driver checks for leaks after every sequence (__lsan_do_recoverable_leak_check);
    # a check at exit would report them again, against the last sequence
    "LSAN_OPTIONS": "report_objects=0:leak_check_at_exit=0",
}
REPORT_PATTERNS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:", "SUMMARY: ",
                   "AddressSanitizer:DEADLYSIGNAL")


# ----------------------------------------------------------------------------- builds

def fuzz_resource(local_deflection=True) -> bytes:
    """A small catenary (2 spans of scenarios/en50318_300.toml, 2 m elements: 149 DOFs), so that a
    doStep costs little and many sequences fit in a run; the static local deflection, or with
    ``local_deflection="moving-load"`` the kernel (300 km/h, the scenario's step) in the resource
    and a force history in every state."""
    from fmu_builder.resource import system_text
    from simulation.case import section_system, solver_options
    from scenarios.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    c = sc.catenary
    sc = replace(sc, catenary=replace(c, span_lengths=c.span_lengths[:2], dropper_positions=c.dropper_positions[:2],
                                      contact_presag=c.contact_presag[:2], element_length=2.0,
                                      local_deflection=local_deflection))
    return system_text(section_system(sc), solver_options(sc)).encode("ascii")


def fuzz_line_resource() -> bytes:
    """A small line in a moving window: 3 sections of 2 spans of scenarios/en50318_300.toml,
    2 m elements, 1 active span either side, one-span layers (the windows hold one or two
    sections: both EA paths of the kernel)."""
    from catenary_model.line import LineDesign
    from catenary_model.window import MovingWindow, WindowSettings, resolve_settings
    from fmu_builder.resource import windows_text
    from simulation.case import solver_options
    from scenarios.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    c = sc.catenary
    sec = replace(c, span_lengths=c.span_lengths[:2], dropper_positions=c.dropper_positions[:2],
                  contact_presag=c.contact_presag[:2], element_length=2.0, local_deflection=True)
    win = MovingWindow(LineDesign(sec, 3), resolve_settings(WindowSettings(1, 1, 1), sec, sc.run.speed), 0.0)
    return windows_text(win, solver_options(sc)).encode("ascii")


def _resources(model: str, resource: bytes, line_resource: bytes, kernel_resource: bytes) -> dict[str, bytes]:
    return {"catenary": {RESOURCE: resource}, "catenary_kernel": {RESOURCE: kernel_resource},
            "catenary_line": {LINE_RESOURCE: line_resource}}.get(model, {})


def _digest(resource: bytes) -> str:
    h = hashlib.sha256(resource)
    files = sorted(p for p in (ROOT / "fmu_src").rglob("*")
                   if p.is_file() and p.suffix in (".c", ".h") and "tests" not in p.relative_to(ROOT).parts)
    files += sorted((ROOT / "fmu_builder").glob("*.py"))
    for p in files:
        h.update(p.relative_to(ROOT).as_posix().encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:16]


@dataclass
class Target:
    model: str
    fmi: int
    so: Path
    fmu_dir: Path
    table: Path
    driver: Path


def _plausible(v, resource_info) -> tuple[float, float]:
    """A range the generator draws 'ordinary' values from."""
    name = v.name
    if name.startswith("x_") and name[2:].isdigit():
        return resource_info["x_first"] - 1.0, resource_info["x_last"] + 1.0
    if name.startswith("F_contact_"):
        return -500.0, 3000.0          # up to forces that make droppers slack (the kernel's iterations)
    if name in ("z_wire", "z_base"):
        return -0.2, 0.2
    if name in ("v_wire", "v_base"):
        return -2.0, 2.0
    if name == "speed":
        return 0.0, 120.0
    if v.type == "Integer":
        lo = v.min if v.min is not None else 0
        hi = v.max if v.max is not None else (int(v.start) * 2 + 2 if isinstance(v.start, int) else 10)
        return float(lo), float(hi)
    if isinstance(v.start, (int, float)) and not isinstance(v.start, bool) and v.start != 0:
        s = abs(float(v.start))
        return float(v.start) - s, float(v.start) + s
    return -1.0, 1.0


def carbody_presets() -> list[tuple[str, dict[str, float]]]:
    """Parameter sets of the car body that only make sense together: the vehicle example's own
    (scenarios/en50318_300.toml: Fox-Goodwin at 2 ms, two sines), and for four Newmark schemes
    with beta < gamma/2 the stiffness just below, at, just above and far above the limit of
    stability k h^2/m <= 1/(gamma/2 - beta) (Fox-Goodwin at 2 ms: k <= 6 m/h^2 = 4.5e10 N/m for
    30 t); gamma < 1/2 (numerical negative damping, beta >= gamma/2: no stiffness limit applies);
    a valid speed profile; a rigid body; sines whose derivative overflows."""
    from scenarios.scenario import load_scenario
    from simulation.vehicle import CarBody, carbody_parameters
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    example = carbody_parameters(sc, sc.pantographs[0], CarBody(sines=((0.01, 50.0, 0.3), (0.004, 17.0, 1.1))))
    out = [("vehicle_example", example)]
    m, h = example["mass"], example["internal_step"]
    for scheme, beta, gamma in (("fox_goodwin", 1.0 / 12.0, 0.5), ("linear_acceleration", 1.0 / 6.0, 0.5),
                                ("gamma_0.6", 0.25, 0.6), ("beta_1e-3", 1e-3, 0.5)):
        limit = m / (h * h * (gamma / 2.0 - beta))
        for where, f in (("below", 1.0 - 1e-6), ("at", 1.0), ("above", 1.0 + 1e-6), ("far_above", 4.0)):
            out.append((f"{scheme}_{where}_limit", {**example, "beta": beta, "gamma": gamma, "stiffness": limit * f}))
    for omega_h in (0.5, 2.0, 3.0):
        out.append((f"gamma_0.4_omega_h_{omega_h}", {**example, "beta": 0.25, "gamma": 0.4,
                                                     "stiffness": m * omega_h ** 2 / (h * h)}))
    out.append(("speed_profile", {**example, "n_profile": 3, "profile_t_1": 0.0, "profile_t_2": 0.01,
                                  "profile_t_3": 0.03, "profile_v_1": 1.0, "profile_v_2": 83.0, "profile_v_3": 40.0}))
    out.append(("rigid", {**example, "rigid": 1, "internal_step": 1e-5}))
    out.append(("overflowing_sine", {**example, "amplitude_1": 1e300, "wavelength_1": 1e-300}))
    return out


PRESETS = {"carbody": carbody_presets}


def write_table(path: Path, model: str, fmi: int, resources: dict[str, bytes], token: str) -> None:
    from fmu_builder.build import LAYER_LOG_CATEGORIES, model_spec, model_variables
    spec = model_spec(_spec_name(model))
    table = model_variables(spec, resources)
    info = {"x_first": 0.0, "x_last": 0.0}
    if _spec_name(model) == "catenary":
        from fmu_builder.catenary_fmu import _resource_info
        info = _resource_info(resources)
    lines = [f"token {token}", f"resource {next(iter(resources)) if resources else '-'}",
             f"step {spec.default_experiment.get('stepSize', 1e-3)!r}"]
    lines += [f"category {n}" for n, _ in list(LAYER_LOG_CATEGORIES) + list(spec.log_categories)]
    for vr, v in enumerate(table):
        lo, hi = _plausible(v, info)
        start = float(v.start) if isinstance(v.start, (int, float)) else 0.0
        lines.append(f"var {vr} {v.type[0]} {v.causality} {lo!r} {hi!r} {start!r} {v.name}")
    vr_of = {v.name: vr for vr, v in enumerate(table)}
    for name, values in PRESETS.get(model, lambda: [])():
        lines.append(f"preset {name} " + " ".join(f"{vr_of[k]}={float(x)!r}" for k, x in values.items()))
    path.write_text("\n".join(lines) + "\n")


def _compile_driver(out: Path, fmi: int) -> Path:
    from fmu_builder.build import fmi_include_dir
    cc = os.environ.get("CC", "cc")
    exe = out / f"fmu_fuzz_driver_fmi{fmi}"
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-O1", "-fsanitize=address,undefined",
           "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer", f"-DFMI_VERSION={fmi}",
           f"-I{fmi_include_dir()}", str(DRIVER_SOURCE), "-o", str(exe), "-ldl", "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"cannot compile the fuzz driver:\n{' '.join(cmd)}\n{result.stderr}")
    return exe


def build_targets(models=MODELS, versions=VERSIONS, cache_dir: Path | None = None, log=print) -> list[Target]:
    """Sanitized FMUs + driver binaries for every (model, version), reused while nothing
    they are made from changed."""
    from fmu_builder.build import build_fmu
    resource = fuzz_resource()
    line_resource = fuzz_line_resource()
    kernel_resource = fuzz_resource("moving-load")
    root = Path(cache_dir or os.environ.get("FMU_FUZZ_CACHE", Path(tempfile.gettempdir()) / "fmu-fuzz-cache"))
    d = root / _digest(resource + line_resource + kernel_resource)
    jobs = [(m, v) for m in models for v in versions]
    missing = [(m, v) for m, v in jobs if not (d / "fmus" / f"{m}_fmi{v}_asan.fmu").exists()]
    if missing:
        (d / "fmus").mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix="build-", dir=d))
        log(f"building sanitized FMUs ({', '.join(f'{m}/FMI{v}' for m, v in missing)}) into {d} ...")
        t0 = time.time()

        def one(job):
            model, fmi = job
            name = f"{model}_fmi{fmi}_asan.fmu"
            built = build_fmu(_spec_name(model), tmp / name, fmi, sanitize=True, file_name=name,
                              resources=_resources(model, resource, line_resource, kernel_resource))
            try:                       # one rename per FMU: a concurrent build of the same one is harmless
                built.rename(d / "fmus" / name)
            except OSError:
                if not (d / "fmus" / name).exists():
                    raise

        try:
            with ThreadPoolExecutor(max_workers=2) as pool:
                list(pool.map(one, missing))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        log(f"built in {time.time() - t0:.0f} s")
    drivers = d / ("drivers-" + hashlib.sha256(DRIVER_SOURCE.read_bytes()).hexdigest()[:12])
    if not all((drivers / f"fmu_fuzz_driver_fmi{v}").exists() for v in VERSIONS):
        tmp = Path(tempfile.mkdtemp(prefix="drivers-", dir=d))
        try:
            for v in VERSIONS:
                _compile_driver(tmp, v)
            try:
                tmp.rename(drivers)
            except OSError:
                shutil.rmtree(tmp, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    targets = []
    for model, fmi in jobs:
        fmu = d / "fmus" / f"{model}_fmi{fmi}_asan.fmu"
        fmu_dir = d / "unzipped" / f"{model}{fmi}"
        if not (fmu_dir / "modelDescription.xml").exists():
            with zipfile.ZipFile(fmu) as zf:
                zf.extractall(fmu_dir)
        so = next((fmu_dir / "binaries").glob(f"*/{_spec_name(model)}.so"))
        (fmu_dir / "resources").mkdir(exist_ok=True)
        table = d / f"{model}{fmi}.table"
        if True:                    # cheap, and follows changes of _plausible
            xml = (fmu_dir / "modelDescription.xml").read_text()
            token = re.search(r'(?:guid|instantiationToken)="([^"]+)"', xml).group(1)
            write_table(table, model, fmi, _resources(model, resource, line_resource, kernel_resource), token)
        targets.append(Target(model, fmi, so, fmu_dir, table, drivers / f"fmu_fuzz_driver_fmi{fmi}"))
    return targets


# ----------------------------------------------------------------------------- running

@dataclass
class Finding:
    model: str
    fmi: int
    seq: int
    seed: int
    kind: str
    detail: str

    def replay(self) -> str:
        return f"python3 scripts/fuzz_fmus.py --replay {self.model} {self.fmi} {self.seed}"


@dataclass
class Result:
    sequences: int = 0
    calls: int = 0
    findings: list[Finding] = field(default_factory=list)
    processes: int = 0
    counters: dict = field(default_factory=dict)

    def add(self, other: "Result") -> None:
        self.sequences += other.sequences
        self.calls += other.calls
        self.processes += other.processes
        self.findings += other.findings
        for k, v in other.counters.items():
            self.counters[k] = self.counters.get(k, 0) + v


def _sanitizer_excerpt(stderr: str) -> str:
    lines = stderr.splitlines()
    for i, line in enumerate(lines):
        if any(p in line for p in REPORT_PATTERNS):
            frames = [x.strip() for x in lines[i + 1:i + 40] if x.strip().startswith("#")][:8]
            return " | ".join([line.strip()] + frames)
    return "\n".join(lines[-5:])


def run_batch(target: Target, seed: int, first: int, count: int, work: Path, timeout: float,
              seq_seed: int | None = None, verbose: bool = False) -> tuple[Result, int, str]:
    """Runs sequences first .. first+count-1 in one process.  Returns the result, the next
    sequence index not yet run (a crash or hang stops the batch) and the raw output."""
    cmd = [str(target.driver), str(target.so), str(target.fmu_dir), str(target.table), str(work), str(seed),
           str(first), str(count)]
    if seq_seed is not None:
        cmd += ["--seq-seed", str(seq_seed)]
    if verbose:
        cmd.append("--verbose")
    env = {"PATH": "/usr/bin:/bin", **SANITIZER_ENV}
    res = Result(processes=1)
    timed_out = False
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, errors="replace")
        out, err, rc = proc.stdout, proc.stderr, proc.returncode
    except subprocess.TimeoutExpired as exc:          # subprocess.run kills the child
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        rc, timed_out = -9, True
    last = None
    done = False
    for line in out.splitlines():
        if line.startswith("BEGIN "):
            m = re.match(r"BEGIN seq=(\d+) seed=(\d+)", line)
            last = (int(m.group(1)), int(m.group(2)))
            res.sequences += 1
        elif line.startswith("FINDING "):
            m = re.match(r"FINDING seq=(\d+) seed=(\d+) kind=(\S+) call=(\S+): (.*)", line)
            if m:
                res.findings.append(Finding(target.model, target.fmi, int(m.group(1)), int(m.group(2)), m.group(3),
                                            f"{m.group(4)}: {m.group(5)}"))
        elif line.startswith("DONE "):
            done = True
            for key, value in re.findall(r"(\w+)=(\d+)", line):
                if key == "calls":
                    res.calls += int(value)
                elif key != "sequences" and key != "findings":
                    res.counters[key] = res.counters.get(key, 0) + int(value)
    leak_stop = any(f.kind == "leak" and "LeakSanitizer" in f.detail for f in res.findings)
    report = any(p in err for p in REPORT_PATTERNS) and not leak_stop
    next_index = first + count
    if leak_stop and last is not None and seq_seed is None:
        next_index = last[0] + 1                       # the driver stopped after a leak
    if not done or report or timed_out:
        if last is None:
            raise RuntimeError(f"the fuzz driver did not start:\n{err[-3000:]}")
        kind = "timeout" if timed_out else ("sanitizer" if report else f"crash(rc={rc})")
        hung = any(f.kind == "hang" for f in res.findings)
        if not hung:
            res.findings.append(Finding(target.model, target.fmi, last[0], last[1], kind, _sanitizer_excerpt(err)))
        if seq_seed is None:
            next_index = last[0] + 1
    return res, next_index, out + err


def fuzz(targets: list[Target], sequences: int, seed: int, batch: int = 250, jobs: int = 1,
         timeout: float = 600.0, log=print) -> Result:
    """`sequences` in total, shared by the targets; batches run on `jobs` threads."""
    total = Result()
    per = [sequences // len(targets) + (1 if i < sequences % len(targets) else 0) for i in range(len(targets))]
    work_root = Path(tempfile.mkdtemp(prefix="fmu-fuzz-"))
    t0 = time.time()

    def run_target(i):
        target, n = targets[i], per[i]
        # the index space of each target is its own: (seed, target) -> master seed
        master = seed * 1000 + MODELS.index(target.model) * 10 + target.fmi
        res = Result()
        work = work_root / f"{target.model}{target.fmi}"
        work.mkdir()
        index = 0
        while index < n:
            count = min(batch, n - index)
            r, index, _ = run_batch(target, master, index, count, work, timeout)
            res.add(r)
            for f in r.findings:
                log(f"  FINDING {f.model} FMI {f.fmi} seq {f.seq}: {f.kind} {f.detail}\n    replay: {f.replay()}")
        log(f"  {target.model} FMI {target.fmi}: {res.sequences} sequences, {res.calls} calls, "
            f"{len(res.findings)} findings, {res.counters} ({time.time() - t0:.0f} s)")
        return res

    try:
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            for r in pool.map(run_target, range(len(targets))):
                total.add(r)
    finally:
        shutil.rmtree(work_root, ignore_errors=True)
    return total


def replay(target: Target, seq_seed: int, timeout: float = 600.0) -> str:
    work = Path(tempfile.mkdtemp(prefix="fmu-fuzz-replay-"))
    try:
        _, _, output = run_batch(target, 0, 0, 1, work, timeout, seq_seed=seq_seed, verbose=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return output


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", type=int, default=1000, help="total number of sequences")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--fmi", type=int, nargs="+", choices=VERSIONS, default=list(VERSIONS))
    parser.add_argument("--model", nargs="+", choices=MODELS, default=list(MODELS))
    parser.add_argument("--batch", type=int, default=250, help="sequences per driver process")
    parser.add_argument("--jobs", type=int, default=1, help="driver processes at a time")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per driver process")
    parser.add_argument("--cache", type=Path, default=None, help="build cache directory")
    parser.add_argument("--replay", nargs=3, metavar=("MODEL", "FMI", "SEQ_SEED"),
                        help="run one sequence with every call printed")
    args = parser.parse_args(argv)
    if args.replay:
        model, fmi, s = args.replay
        target, = build_targets([model], [int(fmi)], args.cache)
        print(replay(target, int(s), args.timeout))
        return 0
    t0 = time.time()
    targets = build_targets(args.model, args.fmi, args.cache)
    t1 = time.time()
    print(f"fuzzing {args.sequences} sequences, seed {args.seed}, over "
          + ", ".join(f"{t.model}/FMI{t.fmi}" for t in targets))
    result = fuzz(targets, args.sequences, args.seed, args.batch, args.jobs, args.timeout)
    t2 = time.time()
    kinds: dict[str, int] = {}
    for f in result.findings:
        kinds[f.kind] = kinds.get(f.kind, 0) + 1
    print(f"{result.sequences} sequences, {result.calls} FMI calls, {result.processes} processes, "
          f"{len(result.findings)} findings {kinds if kinds else ''}; build {t1 - t0:.0f} s, fuzzing {t2 - t1:.0f} s")
    for f in result.findings[:50]:
        print(f"  {f.model} FMI {f.fmi} seq {f.seq} seed {f.seed}: {f.kind}: {f.detail}\n    {f.replay()}")
    return 1 if result.findings else 0


if __name__ == "__main__":
    raise SystemExit(main())
