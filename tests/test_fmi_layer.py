"""The shared FMI layer (fmu_src/include, fmu_src/src) and the builder, through the pantograph FMU."""

import ctypes
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmu_helpers import require
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmu_builder.build import (
    FMU_SRC,
    BuildError,
    ModelSpec,
    Variable,
    build_fmu,
    fmi_include_dir,
    model_variables,
)
from cosim.host import FmuInstance
from fmu_builder.pantograph_fmu import SPEC
from fmu_helpers import resource_model_spec

VERSIONS = (2, 3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    # Same directory as tests/test_pantograph_fmu.py: the session builds each FMU once.
    out = tmp_path_factory.getbasetemp() / "pantograph_fmus"
    return {v: (out / f"pantograph_fmi{v}.fmu") if (out / f"pantograph_fmi{v}.fmu").exists()
            else build_fmu("pantograph", out, v) for v in VERSIONS}


def unzip(fmu: Path, target: Path) -> Path:
    target.mkdir(parents=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(target)
    return target


def binary(unzipped: Path) -> Path:
    return next((unzipped / "binaries").glob("*/*.so"))


# ------------------------------------------------------------------- exports

def standard_functions(version: int) -> set[str]:
    """Every function the standard header declares (one fmiXxxTYPE typedef each)."""
    text = (fmi_include_dir() / f"fmi{version}FunctionTypes.h").read_text()
    return set(re.findall(rf"\b(fmi{version}[A-Za-z0-9]+)TYPE\b", text))


@pytest.mark.parametrize("version", VERSIONS)
def test_exports_exactly_the_fmi_api(fmus, version, tmp_path):
    require("nm")
    so = binary(unzip(fmus[version], tmp_path / "u"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.strip()}
    expected = standard_functions(version)
    assert len(expected) == (44 if version == 2 else 75)
    assert exported == expected   # everything of the standard, nothing else (-fvisibility=hidden)


# ------------------------------------------------------------------- generated table

@pytest.mark.parametrize("version", VERSIONS)
def test_generated_header_agrees_with_model_description(fmus, version, tmp_path):
    root = unzip(fmus[version], tmp_path / "u")
    header = (root / "sources" / "fmu_variables.h").read_text()
    defines = dict(re.findall(r"#define VR_(\w+) (\d+)u", header))
    md = read_model_description(str(fmus[version]))
    assert {v.name: str(v.valueReference) for v in md.modelVariables} == defines
    token = md.guid if version == 2 else md.instantiationToken
    assert f'#define FMU_INSTANTIATION_TOKEN "{token}"' in header
    assert "#define FMU_GROUP_m_COUNT 3" in header
    if version == 3:
        assert (root / "sources" / "buildDescription.xml").is_file()
    else:
        files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        assert set(files) == {p.name for p in (root / "sources").glob("*.c")}


def test_tokens_differ_per_version_and_resource(tmp_path):
    from fmu_builder.build import fmu_token
    one = fmu_token("pantograph", 2, {"data.txt": b"one"})
    assert one != fmu_token("pantograph", 2, {"data.txt": b"two"})
    assert one == fmu_token("pantograph", 2, {"data.txt": b"one"})      # deterministic
    assert one != fmu_token("pantograph", 3, {"data.txt": b"one"})
    assert one != fmu_token("pantograph", 2, {"data.txt": b"one"}, sanitize=True)
    assert fmu_token("pantograph", 2) != fmu_token(resource_model_spec(), 2, {"table.txt": b"1 2"})
    fmu = build_fmu("pantograph", tmp_path, 2, resources={"data.txt": b"one"})
    assert read_model_description(str(fmu)).guid == one
    assert zipfile.ZipFile(fmu).read("resources/data.txt") == b"one"
    explicit = build_fmu("pantograph", tmp_path, 2, guid="{12345678-1234-5678-1234-567812345678}",
                                    file_name="explicit.fmu")
    assert read_model_description(str(explicit)).guid == "{12345678-1234-5678-1234-567812345678}"


@pytest.mark.parametrize("bad, words", [
    ([Variable("u", "Real", "input", "continuous")], "start value is required"),
    ([Variable("p", "Real", "parameter", "fixed", start=1.0)] * 2, "duplicate"),
    ([Variable("y", "Real", "output", "continuous", start=1.0)], "must not have a start"),
    ([Variable("1x", "Real", "parameter", "fixed", start=1.0)], "C identifier"),
    ([Variable("p", "Real", "parameter", "continuous", start=1.0)], "not allowed"),
    ([Variable("a", "Real", "parameter", "fixed", start=1.0, group="g"),
      Variable("b", "Real", "parameter", "fixed", start=1.0),
      Variable("c", "Real", "parameter", "fixed", start=1.0, group="g")], "not consecutive"),
    ([Variable("y", "Real", "output", "continuous", dependencies=("nope",))], "not an input"),
    ([Variable("n", "Integer", "parameter", "fixed", start=5, max=3)], "above max"),
])
def test_variable_table_is_checked(bad, words):
    spec = ModelSpec("t", "test", bad)
    with pytest.raises(BuildError, match=words):
        model_variables(spec)


def test_pantograph_table():
    table = model_variables(SPEC)
    assert table[0].name == "time"
    names = [v.name for v in table]
    for n in ("z_wire", "v_wire", "z_base", "v_base", "speed", "F_contact", "z_head", "z_2", "z_3",
              "v_head", "in_contact", "x", "x0", "internal_step", "beta", "gamma", "n_masses"):
        assert n in names


# ------------------------------------------------------------------- instance handling

def test_resource_location_with_special_characters(fmus, tmp_path):
    """fmuResourceLocation (FMI 2 URI, percent-encoded) and resourcePath (FMI 3) are decoded;
    '%' and '#' survive the FMI 2 logger's printf/# escaping."""
    for v in VERSIONS:
        target = unzip(fmus[v], tmp_path / f"dir with space %41 #{v}")
        inst = FmuInstance(fmus[v], unzip_dir=target, logging_on=True)
        try:
            messages = [m for _, cat, m in inst.messages if cat == "logEvents" and "resources in" in m]
            expected = f"{target / 'resources'}/"
            if v == 2:
                # FMI 2 logger convention: '#' is an escape character ("##" is a literal '#');
                # fmpy's proxy applies the printf formatting ('%%' -> '%') but not this one.
                expected = expected.replace("#", "##")
            assert messages == [f"instantiated pantograph (FMI {v}), resources in '{expected}'"]
        finally:
            inst.free()


def test_two_instances_share_nothing(fmus, tmp_path):
    for v in VERSIONS:
        unzipped = tmp_path / f"shared{v}"       # one loaded library for both instances
        with FmuInstance(fmus[v], "a", unzip_dir=unzipped) as a, FmuInstance(fmus[v], "b", unzip_dir=unzipped) as b:
            a.initialize(parameters={"static_force": 90.0})
            b.initialize()
            assert a.get("F_contact") == [90.0] and b.get("F_contact") == [120.0]
            with pytest.raises(FMICallException):
                a.set({"z_wire": float("inf")})      # a goes to the error state ...
            b.set({"z_wire": 0.01})
            b.do_step(0.0, 1e-3)                     # ... b carries on
            a.reset()
            a.initialize()
            assert a.get("F_contact") == [120.0]


def test_fmi2_uses_host_allocator(fmus):
    """All memory of an FMI 2 instance comes from the host's callbacks and is returned."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    live = set()

    def allocate(n, size):
        p = calloc(n, size)
        live.add(p)
        return p

    def release(p):
        if p:
            live.discard(p)
            free(p)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda *args: None)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(release)
    md = read_model_description(str(fmus[2]))
    import tempfile
    from fmpy import extract
    d = tempfile.mkdtemp()
    try:
        extract(str(fmus[2]), d)
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="pantograph", instanceName="alloc")
        s.instantiate(callbacks=callbacks)
        assert len(live) >= 3                  # instance, name, model data (+ resource path)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        state = s.getFMUstate()
        n = len(live)
        s.freeFMUstate(state)
        assert len(live) == n - 1
        s.freeInstance()
        assert live == set()
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_debug_logging_categories(fmus):
    for v in VERSIONS:
        with FmuInstance(fmus[v]) as inst:
            inst.fmu.setDebugLogging(True, ["logEvents"])
            inst.initialize()
            assert any(cat == "logEvents" for _, cat, _ in inst.messages)
            with pytest.raises(FMICallException):
                inst.fmu.setDebugLogging(True, ["noSuchCategory"])
            assert any("unknown log category 'noSuchCategory'" in m for _, _, m in inst.messages)


def test_fmi2_status_queries(fmus):
    from fmpy.fmi2 import fmi2DoStepStatus, fmi2LastSuccessfulTime, fmi2Terminated
    with FmuInstance(fmus[2]) as inst:
        inst.initialize()
        inst.do_step(0.0, 0.25)
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.25
        assert inst.fmu.getBooleanStatus(fmi2Terminated) == 0
        with pytest.raises(FMICallException) as info:
            inst.fmu.getStatus(fmi2DoStepStatus)
        assert info.value.status == 2           # Discard: "not available", instance still usable
        inst.do_step(0.25, 0.25)


@pytest.mark.parametrize("version", VERSIONS)
def test_unsupported_functions_return_error(fmus, version):
    with FmuInstance(fmus[version]) as inst:
        inst.initialize()
        f = inst.fmu
        vr_F, vr_z = inst.vr["F_contact"], inst.vr["z_wire"]
        with pytest.raises(FMICallException):
            f.getDirectionalDerivative([vr_F], [vr_z], [1.0])
        assert any("not supported" in m for _, _, m in inst.messages)
        inst.reset()
        inst.initialize()
        with pytest.raises(FMICallException):
            if version == 2:
                f.setRealInputDerivatives([vr_z], [1], [0.0])
            else:
                f.getOutputDerivatives([vr_F], [1])


def test_fmi3_model_exchange_entry_point_refuses(fmus, tmp_path):
    root = unzip(fmus[3], tmp_path / "u")
    lib = ctypes.CDLL(str(binary(root)))
    messages = []
    LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
    log = LOG(lambda env, status, cat, msg: messages.append(msg.decode()))
    f = lib.fmi3InstantiateModelExchange
    f.restype = ctypes.c_void_p
    f.argtypes = [ctypes.c_char_p] * 3 + [ctypes.c_bool] * 2 + [ctypes.c_void_p, LOG]
    md = read_model_description(str(fmus[3]))
    assert f(b"me", md.instantiationToken.encode(), None, False, False, None, log) is None
    assert messages and "co-simulation only" in messages[0]


# ------------------------------------------------------------------- source FMU

@pytest.mark.parametrize("version", VERSIONS)
def test_sources_build_with_fmpy(fmus, version, tmp_path):
    """sources/ + SourceFiles / buildDescription.xml are complete: fmpy rebuilds the binary."""
    require("cmake")
    from fmpy.build import build_platform_binary
    root = unzip(fmus[version], tmp_path / "u")
    shutil.rmtree(root / "binaries")
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(root, build_dir=build_dir)
    assert binary(root).is_file()
    with FmuInstance(fmus[version], unzip_dir=root) as inst:
        inst.initialize()
        inst.set({"z_wire": 0.001})
        inst.do_step(0.0, 1e-3)
        assert 0.0 < inst.get("F_contact")[0] < 120.0


# ------------------------------------------------------------------- sanitizers

@pytest.mark.parametrize("version", VERSIONS)
def test_sanitizer_driver(version, tmp_path):
    """ASan + UBSan + LeakSanitizer build, driven by the C driver in fmu_src/tests."""
    cc = require("cc")
    fmu = build_fmu("pantograph", tmp_path, version, sanitize=True)
    root = unzip(fmu, tmp_path / "with space")
    driver = tmp_path / "driver"
    compile_cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-O1",
                   "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                   f"-DFMI_VERSION={version}", f"-I{root / 'sources'}", f"-I{fmi_include_dir()}",
                   str(FMU_SRC / "tests" / "pantograph_driver.c"), "-o", str(driver), "-ldl", "-lm"]
    subprocess.run(compile_cmd, check=True, capture_output=True, text=True)
    location = (root / "resources").as_uri() if version == 2 else str(root / "resources") + "/"
    result = subprocess.run([str(driver), str(binary(root)), location], capture_output=True, text=True,
                            timeout=120, env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
                                              "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "DRIVER OK" in result.stdout
    assert "Sanitizer" not in output and "runtime error" not in output, output


# ------------------------------------------------------------------- a second model



@pytest.mark.parametrize("version", VERSIONS)
def test_second_model_with_resource(version, tmp_path):
    from fmpy.validation import validate_fmu
    from fmu_builder.build import build_fmu
    table = b"1.5 2.5\n-4 8 16\n"
    fmu = build_fmu(resource_model_spec(), tmp_path, version, resources={"table.txt": table})
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert [v.name for v in md.modelVariables if v.name.startswith("value_")] == [f"value_{i}" for i in range(1, 6)]
    values = [f"value_{i}" for i in range(1, 6)]
    with FmuInstance(fmu) as inst:
        inst.set({"label": "pan #1 100%", "scale": 2})
        inst.initialize(inputs={"u": 0.5})
        assert inst.get(*values) == [3.5, 5.5, -7.5, 16.5, 32.5]
        label = inst.get("label_out")[0]
        assert (label.decode() if isinstance(label, bytes) else label) == "pan #1 100%"
        inst.set({"gain": 0.5})                      # tunable: allowed in step mode
        inst.do_step(0.0, 0.1)
        assert inst.get("steps", "value_1") == [1, 2.0]
        state = inst.get_state()
        inst.set({"fail_step": True})
        with pytest.raises(FMICallException) as info:
            inst.do_step(0.1, 0.1)
        assert info.value.status == 2                # Discard
        if version == 2:
            from fmpy.fmi2 import fmi2LastSuccessfulTime
            assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.1)
            with pytest.raises(FMICallException):
                inst.do_step(0.1, 0.1)               # stepFailed: only restore/terminate/reset
        inst.set_state(state)                        # roll back and carry on
        inst.do_step(0.1, 0.1)
        assert inst.get("steps") == [2]
        with pytest.raises(FMICallException):
            inst.set({"scale": 3})                   # fixed
        assert any("'scale'" in m and "cannot be set" in m for _, _, m in inst.messages)


def test_second_model_missing_resource_fails_cleanly(tmp_path):
    from fmu_builder.build import build_fmu
    fmu = build_fmu(resource_model_spec(), tmp_path, 2, resources={"table.txt": b"1 2"})
    root = unzip(fmu, tmp_path / "u")
    messages = []
    (root / "resources" / "table.txt").write_text("1 2 3")      # does not match the build
    with pytest.raises(Exception, match="instantiate"):
        FmuInstance(fmu, unzip_dir=root, log=lambda status, category, message: messages.append(message))
    assert any("table.txt has 3 values, the FMU was built for 2" in m for m in messages)
    (root / "resources" / "table.txt").unlink()
    with pytest.raises(Exception, match="instantiate"):
        FmuInstance(fmu, unzip_dir=root, log=lambda status, category, message: messages.append(message))
    assert any("cannot open resource file" in m and "table.txt" in m for m in messages)
