"""Build FMI 2.0 / 3.0 co-simulation FMUs from the C sources in fmu_src/.

One builder for every model.  A model is described once, in Python, by a `ModelSpec`: its
variable table (a list of `Variable`), default experiment, constants and log categories.
From that single table the builder writes

* modelDescription.xml (FMI 2.0 or 3.0: units, start values, ModelStructure, capabilities),
* fmu_variables.h / fmu_variables.c, the C side of the same table (value references, names,
  types, causality/variability/initial, start values, instantiation token, log categories),

compiles fmu_src/include + fmu_src/src (the shared FMI layer) + fmu_src/<model>/ with the
machine's C compiler, and zips modelDescription.xml, binaries/, sources/ and resources/.

The sources are copied flat into sources/ (plus buildDescription.xml for FMI 3 and the
SourceFiles list for FMI 2), so the FMU also builds from source with any importer that
provides the standard FMI headers (e.g. fmpy.build.build_platform_binary).

Usage::

    from fmu_builder.build import build_fmu
    fmu = build_fmu("pantograph", "build", fmi_version=3)

A new model registers a `ModelSpec` under its name (see `register_model` and the
`_KNOWN_SPECS` table) and provides fmu_src/<name>/config.h + model.c implementing
fmu_src/include/model.h.
"""

from __future__ import annotations

import hashlib
import importlib
import keyword
import math
import os
import re
import shutil
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

__all__ = [
    "Variable",
    "ModelSpec",
    "BuildError",
    "register_model",
    "model_spec",
    "model_variables",
    "build_fmu",
    "fmu_token",
    "generate_c_table",
    "model_description_xml",
    "FMU_SRC",
    "LAYER_LOG_CATEGORIES",
]

REPO_ROOT = Path(__file__).resolve().parent.parent
FMU_SRC = REPO_ROOT / "fmu_src"

Number = Union[int, float]
StartValue = Union[int, float, bool, str, None]
ResourceValue = Union[bytes, str, os.PathLike]

# Flags required for the shipped binary (warnings are errors: the sources must stay clean).
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden", "-fPIC", "-O2")
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                  "-fno-omit-frame-pointer", "-g")

# Categories the shared FMI layer logs to (cosimulation.c uses FMU_LOG_EVENTS etc.).
LAYER_LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logEvents", "Mode changes, initialization and step information"),
    ("logStatusWarning", "Messages with status Warning"),
    ("logStatusDiscard", "Messages with status Discard"),
    ("logStatusError", "Messages with status Error (wrong calls, invalid values, failed steps)"),
    ("logStatusFatal", "Messages with status Fatal"),
)

# SI base-unit exponents of the units the models use (FMI UnitDefinitions / BaseUnit).
UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg/m": {"kg": 1, "m": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.s2/m2": {"kg": 1, "m": -1},
    "Hz": {"s": -1},
    "m/N": {"kg": -1, "s": 2},          # compliance (catenary look-ahead)
    "m/(N.s)": {"kg": -1, "s": 1},      # velocity compliance
}

_TYPES = ("Real", "Integer", "Boolean", "String")
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent")
_VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
# Allowed `initial` per (causality, variability), default first (FMI 2.0 table, section 2.2.7).
_INITIAL = {
    ("parameter", "fixed"): ("exact",), ("parameter", "tunable"): ("exact",),
    ("calculatedParameter", "fixed"): ("calculated", "approx"),
    ("calculatedParameter", "tunable"): ("calculated", "approx"),
    ("input", "discrete"): (None,), ("input", "continuous"): (None,),
    ("output", "constant"): ("exact",), ("local", "constant"): ("exact",),
    ("local", "fixed"): ("calculated", "approx"), ("local", "tunable"): ("calculated", "approx"),
    ("output", "discrete"): ("calculated", "exact", "approx"),
    ("output", "continuous"): ("calculated", "exact", "approx"),
    ("local", "discrete"): ("calculated", "exact", "approx"),
    ("local", "continuous"): ("calculated", "exact", "approx"),
    ("independent", "continuous"): (None,),
}
_C_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class BuildError(RuntimeError):
    """The FMU could not be built (bad table, compiler failure, ...)."""


# ============================================================================ tables

@dataclass(frozen=True)
class Variable:
    """One scalar FMI variable.  The value reference is its position in the table
    (the builder puts the independent variable `time` first, at value reference 0).

    type:         "Real" (FMI 3 Float64), "Integer" (Int32), "Boolean", "String"
    group:        consecutive variables of one group get FMU_GROUP_<group>_FIRST / _COUNT
                  in fmu_variables.h (arrays such as m_1..m_n, uplift at n supports)
    dependencies: for outputs, the inputs with direct feed-through in Step Mode; () = none
                  (the output depends on the state only); None = not declared (all)
    """

    name: str
    type: str
    causality: str
    variability: str
    description: str = ""
    start: StartValue = None
    unit: str | None = None
    initial: str | None = None
    min: Number | None = None
    max: Number | None = None
    group: str | None = None
    dependencies: tuple[str, ...] | None = None

    @property
    def effective_initial(self) -> str | None:
        if self.initial is not None:
            return self.initial
        return _INITIAL.get((self.causality, self.variability), (None,))[0]


@dataclass(frozen=True)
class ModelSpec:
    """Everything the builder needs to know about one model.

    variables: the table, or a function of the resources (name -> bytes) returning it, for
               models whose variable count follows from a resource (e.g. supports).
    constants: numeric constants shared by Python and C (FMU_CONST_<name> in fmu_variables.h).
    """

    name: str
    description: str
    variables: Sequence[Variable] | Callable[[Mapping[str, bytes]], Sequence[Variable]]
    default_experiment: Mapping[str, float] = field(default_factory=lambda: {"startTime": 0.0,
                                                                               "stopTime": 1.0,
                                                                               "stepSize": 1e-3})
    constants: Mapping[str, Number] = field(default_factory=dict)
    log_categories: tuple[tuple[str, str], ...] = ()
    source_dir: Path | None = None
    libraries: tuple[str, ...] = ("m",)
    version: str = "0.1.0"


# Specs of the project's models, imported lazily ("module:attribute").
_KNOWN_SPECS: dict[str, str] = {
    "pantograph": "fmu_builder.pantograph_fmu:SPEC",
    "catenary": "fmu_builder.catenary_fmu:SPEC",
    "carbody": "fmu_builder.carbody_fmu:SPEC",
}
_REGISTERED: dict[str, ModelSpec] = {}


def register_model(spec: ModelSpec) -> None:
    """Make `spec` buildable by name (replaces an earlier registration of that name)."""
    _REGISTERED[spec.name] = spec


def model_spec(model: str | ModelSpec) -> ModelSpec:
    if isinstance(model, ModelSpec):
        return model
    if model in _REGISTERED:
        return _REGISTERED[model]
    if model not in _KNOWN_SPECS:
        raise BuildError(f"unknown model {model!r}: known are {sorted(set(_KNOWN_SPECS) | set(_REGISTERED))}")
    module_name, attribute = _KNOWN_SPECS[model].split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BuildError(f"model {model!r}: cannot import its spec module {module_name}: {exc}") from exc
    spec = getattr(module, attribute)
    if not isinstance(spec, ModelSpec):
        raise BuildError(f"{_KNOWN_SPECS[model]} is not a ModelSpec")
    return spec


TIME = Variable("time", "Real", "independent", "continuous", "Simulation time", unit="s")


def model_variables(spec: ModelSpec, resources: Mapping[str, bytes] | None = None,
                    variables: Sequence[Variable] | Callable | None = None) -> list[Variable]:
    """The complete, checked variable table (time first), in value-reference order."""
    table = variables if variables is not None else spec.variables
    if callable(table):
        table = table(dict(resources or {}))
    table = [TIME] + list(table)
    _check_table(spec.name, table)
    return table


def _check_table(model: str, table: Sequence[Variable]) -> None:
    problems = []
    names = set()
    for vr, v in enumerate(table):
        where = f"{model}: variable {v.name!r} (value reference {vr})"
        if not _C_IDENTIFIER.match(v.name) or keyword.iskeyword(v.name):
            problems.append(f"{where}: the name must be a C identifier")
        if v.name in names:
            problems.append(f"{where}: duplicate name")
        names.add(v.name)
        if v.type not in _TYPES:
            problems.append(f"{where}: type {v.type!r} not in {_TYPES}")
        if v.causality not in _CAUSALITIES:
            problems.append(f"{where}: causality {v.causality!r} not in {_CAUSALITIES}")
        if v.variability not in _VARIABILITIES:
            problems.append(f"{where}: variability {v.variability!r} not in {_VARIABILITIES}")
        allowed = _INITIAL.get((v.causality, v.variability))
        if allowed is None:
            problems.append(f"{where}: causality={v.causality} with variability={v.variability} is not allowed")
        elif v.initial is not None and v.initial not in allowed:
            problems.append(f"{where}: initial={v.initial} not allowed here (allowed: {allowed})")
        if v.type != "Real" and v.variability == "continuous":
            problems.append(f"{where}: only Real variables can be continuous")
        initial = v.effective_initial
        needs_start = initial in ("exact", "approx") or v.causality == "input"
        if needs_start and v.start is None:
            problems.append(f"{where}: a start value is required")
        if (initial == "calculated" or v.causality == "independent") and v.start is not None:
            problems.append(f"{where}: must not have a start value")
        if v.start is not None:
            problems.extend(_check_start(where, v))
        if v.unit is not None and v.unit not in UNITS:
            problems.append(f"{where}: unit {v.unit!r} unknown (add it to fmu_build.UNITS)")
        if v.dependencies is not None and v.causality != "output":
            problems.append(f"{where}: dependencies are only meaningful for outputs")
    inputs = {v.name for v in table if v.causality == "input"}
    for v in table:
        for d in v.dependencies or ():
            if d not in inputs:
                problems.append(f"{model}: output {v.name!r} depends on {d!r}, which is not an input")
    # Groups must be consecutive so that C can index them from FMU_GROUP_<g>_FIRST.
    seen_groups: dict[str, int] = {}
    for vr, v in enumerate(table):
        if v.group is None:
            continue
        if not _C_IDENTIFIER.match(v.group):
            problems.append(f"{model}: group {v.group!r} must be a C identifier")
        if v.group in seen_groups and table[vr - 1].group != v.group:
            problems.append(f"{model}: group {v.group!r} is not consecutive (at {v.name!r})")
        seen_groups.setdefault(v.group, vr)
    if table[0] != TIME or sum(v.causality == "independent" for v in table) != 1:
        problems.append(f"{model}: exactly one independent variable, 'time', must come first")
    if problems:
        raise BuildError("invalid variable table:\n  " + "\n  ".join(problems))


def _check_start(where: str, v: Variable) -> list[str]:
    s = v.start
    if v.type == "Real":
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s):
            return [f"{where}: Real start {s!r} must be a finite number"]
    elif v.type == "Integer":
        if isinstance(s, bool) or not isinstance(s, int) or not -2**31 <= s < 2**31:
            return [f"{where}: Integer start {s!r} must be a 32-bit int"]
    elif v.type == "Boolean":
        if not isinstance(s, bool):
            return [f"{where}: Boolean start {s!r} must be a bool"]
    elif v.type == "String" and not isinstance(s, str):
        return [f"{where}: String start {s!r} must be a str"]
    problems = []
    if v.min is not None and s < v.min:
        problems.append(f"{where}: start {s!r} below min {v.min!r}")
    if v.max is not None and s > v.max:
        problems.append(f"{where}: start {s!r} above max {v.max!r}")
    return problems


def _log_categories(spec: ModelSpec) -> list[tuple[str, str]]:
    categories = list(LAYER_LOG_CATEGORIES) + list(spec.log_categories)
    if len(categories) > 32:
        raise BuildError("at most 32 log categories (the C layer keeps them in a 32-bit mask)")
    return categories


# ============================================================================ text generation

def _real(x: float) -> str:
    """Round-trip exact decimal for XML and C."""
    return repr(float(x))


def _xml_value(v: Variable, value: StartValue) -> str:
    if v.type == "Real":
        return _real(value)
    if v.type == "Boolean":
        return "true" if value else "false"
    return str(value)


def _c_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '\\"':
            out.append("\\" + ch)
        elif 32 <= ord(ch) < 127:
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


def _macro_suffix(category: str) -> str:
    """logStatusError -> STATUS_ERROR"""
    name = category[3:] if category.startswith("log") else category
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).upper()


def generate_c_table(spec: ModelSpec, table: Sequence[Variable], token: str,
                     fmi_version: int) -> tuple[str, str]:
    """(fmu_variables.h, fmu_variables.c): the C side of the Python variable table."""
    enum_c = {"Real": "TypeReal", "Integer": "TypeInteger", "Boolean": "TypeBoolean", "String": "TypeString"}
    causality_c = {c: "Causality" + c[0].upper() + c[1:] for c in _CAUSALITIES}
    variability_c = {v: "Variability" + v[0].upper() + v[1:] for v in _VARIABILITIES}
    initial_c = {None: "InitialNone", "exact": "InitialExact", "approx": "InitialApprox",
                 "calculated": "InitialCalculated"}
    banner = (f"/* Generated by fmu_builder/build.py from the variable table of model "
              f"'{spec.name}'.\n * Do not edit: change the Python table instead. */\n")
    h = [banner, "#ifndef FMU_VARIABLES_H", "#define FMU_VARIABLES_H", "",
         "/* Sources compiled without -DFMI_VERSION (an FMI 2 source FMU) get the built version. */",
         "#ifndef FMI_VERSION", f"#define FMI_VERSION {fmi_version}", "#endif", "",
         f"#define FMU_MODEL_IDENTIFIER {_c_string(spec.name)}",
         f"#define FMU_INSTANTIATION_TOKEN {_c_string(token)}",
         f"#define FMU_VARIABLE_COUNT {len(table)}", ""]
    for vr, v in enumerate(table):
        h.append(f"#define VR_{v.name} {vr}u")
    groups: dict[str, list[int]] = {}
    for vr, v in enumerate(table):
        if v.group is not None:
            groups.setdefault(v.group, []).append(vr)
    if groups:
        h.append("")
    for g, vrs in groups.items():
        h.append(f"#define FMU_GROUP_{g}_FIRST {vrs[0]}u")
        h.append(f"#define FMU_GROUP_{g}_COUNT {len(vrs)}")
    if spec.constants:
        h.append("")
    for name, value in spec.constants.items():
        if not _C_IDENTIFIER.match(name):
            raise BuildError(f"constant name {name!r} must be a C identifier")
        h.append(f"#define FMU_CONST_{name} {_real(value) if isinstance(value, float) else int(value)}")
    h.append("")
    for i, (name, _) in enumerate(_log_categories(spec)):
        h.append(f"#define FMU_LOG_{_macro_suffix(name)} {i}")
    h += ["", "#endif /* FMU_VARIABLES_H */", ""]

    c = [banner, '#include "model.h"', '#include "fmu_variables.h"', "",
         "const char fmu_model_identifier[] = FMU_MODEL_IDENTIFIER;",
         "const char fmu_instantiation_token[] = FMU_INSTANTIATION_TOKEN;", "",
         "const VariableInfo fmu_variables[] = {"]
    for vr, v in enumerate(table):
        has_start = v.start is not None
        start_real = _real(v.start) if has_start and v.type == "Real" else "0.0"
        start_int = (str(int(v.start)) if has_start and v.type in ("Integer", "Boolean") else "0")
        start_str = _c_string(v.start) if has_start and v.type == "String" else "NULL"
        c.append(f"    /* {vr:3d} */ {{{_c_string(v.name)}, {enum_c[v.type]}, {causality_c[v.causality]}, "
                 f"{variability_c[v.variability]}, {initial_c[v.effective_initial]}, "
                 f"{'true' if has_start else 'false'}, {start_real}, {start_int}, {start_str}}},")
    c += ["};", "", "const size_t fmu_variable_count = sizeof fmu_variables / sizeof fmu_variables[0];", "",
          "const char *const fmu_log_category_names[] = {"]
    c += [f"    {_c_string(name)}," for name, _ in _log_categories(spec)]
    c += ["};", "",
          "const size_t fmu_log_category_count = sizeof fmu_log_category_names / sizeof fmu_log_category_names[0];",
          ""]
    return "\n".join(h), "\n".join(c)


def model_description_xml(spec: ModelSpec, table: Sequence[Variable], token: str, fmi_version: int,
                          source_files: Sequence[str] = ()) -> str:
    """modelDescription.xml for FMI 2.0 or 3.0 co-simulation."""
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    from xml.sax.saxutils import quoteattr as q    # here: it imports urllib (≈ 40 ms a run)
    fmi2 = fmi_version == 2
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    head = (f'<fmiModelDescription fmiVersion="{"2.0" if fmi2 else "3.0"}" modelName={q(spec.name)} '
            f'{"guid" if fmi2 else "instantiationToken"}={q(token)} description={q(spec.description)} '
            f'version={q(spec.version)} generationTool="catenary-cosim fmu_build" '
            f'variableNamingConvention="flat"' + (' numberOfEventIndicators="0"' if fmi2 else "") + ">")
    lines.append(head)
    if fmi2:
        lines.append(
            f'  <CoSimulation modelIdentifier={q(spec.name)} needsExecutionTool="false" '
            'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
            'maxOutputDerivativeOrder="0" canRunAsynchronuously="false" '
            'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false" '
            'canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">')
        if source_files:
            lines.append("    <SourceFiles>")
            lines += [f"      <File name={q(name)}/>" for name in source_files]
            lines.append("    </SourceFiles>")
        lines.append("  </CoSimulation>")
    else:
        lines.append(
            f'  <CoSimulation modelIdentifier={q(spec.name)} needsExecutionTool="false" '
            'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" '
            'canSerializeFMUState="true" providesDirectionalDerivatives="false" '
            'providesAdjointDerivatives="false" providesPerElementDependencies="false" '
            'canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" '
            'providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" '
            'canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" '
            'providesEvaluateDiscreteStates="false"/>')
    units = sorted({v.unit for v in table if v.unit is not None})
    if units:
        lines.append("  <UnitDefinitions>")
        for unit in units:
            exps = " ".join(f'{k}="{e}"' for k, e in UNITS[unit].items())
            lines.append(f"    <Unit name={q(unit)}><BaseUnit {exps}/></Unit>")
        lines.append("  </UnitDefinitions>")
    lines.append("  <LogCategories>")
    lines += [f"    <Category name={q(n)} description={q(d)}/>" for n, d in _log_categories(spec)]
    lines.append("  </LogCategories>")
    de = " ".join(f"{k}={q(_real(v))}" for k, v in spec.default_experiment.items())
    lines.append(f"  <DefaultExperiment {de}/>")
    lines.append("  <ModelVariables>")
    for vr, v in enumerate(table):
        attrs = f"name={q(v.name)} valueReference=\"{vr}\""
        if v.description:
            attrs += f" description={q(v.description)}"
        attrs += f' causality="{v.causality}" variability="{v.variability}"'
        initial = v.effective_initial
        if v.initial is not None or (initial is not None and v.causality not in ("input", "independent")):
            attrs += f' initial="{initial}"'
        type_attrs = ""
        if v.unit is not None:
            type_attrs += f" unit={q(v.unit)}"
        if v.min is not None:
            type_attrs += f' min="{_xml_value(v, v.min)}"'
        if v.max is not None:
            type_attrs += f' max="{_xml_value(v, v.max)}"'
        string_start = v.type == "String" and v.start is not None
        if v.start is not None and not string_start:
            type_attrs += f' start="{_xml_value(v, v.start)}"'
        if fmi2:
            start = f" start={q(v.start)}" if string_start else ""
            lines.append(f"    <ScalarVariable {attrs}>")
            lines.append(f"      <{v.type}{type_attrs}{start}/>")
            lines.append("    </ScalarVariable>")
        else:
            tag = _FMI3_TYPE[v.type]
            if string_start:
                lines.append(f"    <{tag} {attrs}{type_attrs}><Start value={q(v.start)}/></{tag}>")
            else:
                lines.append(f"    <{tag} {attrs}{type_attrs}/>")
    lines.append("  </ModelVariables>")

    index = {v.name: vr for vr, v in enumerate(table)}

    def ref(name: str) -> str:  # FMI 2: 1-based index in ModelVariables; FMI 3: value reference
        return str(index[name] + 1 if fmi2 else index[name])

    def deps(v: Variable) -> str:
        if v.dependencies is None:
            return ""
        return f' dependencies="{" ".join(ref(d) for d in v.dependencies)}"'

    outputs = [v for v in table if v.causality == "output"]
    initial_unknowns = [v for v in table
                        if (v.causality == "output" and v.effective_initial in ("approx", "calculated"))
                        or v.causality == "calculatedParameter"]
    lines.append("  <ModelStructure>")
    if fmi2:
        if outputs:
            lines.append("    <Outputs>")
            lines += [f'      <Unknown index="{ref(v.name)}"{deps(v)}/>' for v in outputs]
            lines.append("    </Outputs>")
        if initial_unknowns:
            # Dependencies omitted: in initialization mode the outputs depend on all
            # parameters and inputs (static equilibrium).
            lines.append("    <InitialUnknowns>")
            lines += [f'      <Unknown index="{ref(v.name)}"/>' for v in initial_unknowns]
            lines.append("    </InitialUnknowns>")
    else:
        lines += [f'    <Output valueReference="{ref(v.name)}"{deps(v)}/>' for v in outputs]
        lines += [f'    <InitialUnknown valueReference="{ref(v.name)}"/>' for v in initial_unknowns]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def build_description_xml(spec: ModelSpec, source_files: Sequence[str], fmi_version: int) -> str:
    from xml.sax.saxutils import quoteattr as q
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<fmiBuildDescription fmiVersion="3.0">',
             f"  <BuildConfiguration modelIdentifier={q(spec.name)}>",
             '    <SourceFileSet language="C99">']
    lines += [f"      <SourceFile name={q(name)}/>" for name in source_files]
    lines += [f'      <PreprocessorDefinition name="FMI_VERSION" value="{fmi_version}"/>',
              '      <IncludeDirectory name="."/>',
              "    </SourceFileSet>"]
    lines += [f"    <Library name={q(lib)}/>" for lib in spec.libraries]
    lines += ["  </BuildConfiguration>", "</fmiBuildDescription>", ""]
    return "\n".join(lines)


# ============================================================================ build

def fmi_include_dir() -> Path:
    """The standard FMI 2 and 3 headers shipped with fmpy."""
    import fmpy
    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file() or not (path / "fmi3Functions.h").is_file():
        raise BuildError(f"FMI headers not found in {path}")
    return path


def _read_resources(resources: Mapping[str, ResourceValue]) -> dict[str, bytes]:
    out = {}
    for name, value in resources.items():
        parts = Path(name).parts
        if not parts or Path(name).is_absolute() or ".." in parts or "\\" in name:
            raise BuildError(f"resource name {name!r} must be a relative path inside resources/")
        out[Path(name).as_posix()] = value if isinstance(value, bytes) else Path(value).read_bytes()
    return out


def _collect_sources(spec: ModelSpec, fmi_version: int) -> dict[str, Path]:
    """Flat name -> source path: the shared layer plus the model directory."""
    model_dir = spec.source_dir or FMU_SRC / spec.name
    if not (model_dir / "model.c").is_file():
        raise BuildError(f"model {spec.name!r}: {model_dir / 'model.c'} not found")
    files = sorted((FMU_SRC / "include").glob("*.h"))
    files += [FMU_SRC / "src" / "cosimulation.c", FMU_SRC / "src" / f"fmi{fmi_version}Functions.c"]
    files += sorted(p for p in model_dir.iterdir() if p.suffix in (".c", ".h") and p.is_file())
    sources: dict[str, Path] = {}
    for path in files:
        if path.name in sources or path.name in ("fmu_variables.h", "fmu_variables.c"):
            raise BuildError(f"source name clash when flattening: {path} vs {sources.get(path.name)}")
        sources[path.name] = path
    return sources


def _token(spec: ModelSpec, fmi_version: int, table: Sequence[Variable], sources: Mapping[str, Path],
           resources: Mapping[str, bytes], sanitize: bool) -> str:
    """A GUID derived from everything that makes a build different (model, FMI version,
    variable table, C sources, resource content, sanitizer)."""
    h = hashlib.sha256()
    h.update(f"{spec.name}\0fmi{fmi_version}\0sanitize={sanitize}\0".encode())
    h.update(repr([(v.name, v.type, v.causality, v.variability, v.start, v.unit, v.initial)
                   for v in table]).encode())
    h.update(repr(sorted(spec.constants.items())).encode())
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name].read_bytes() + b"\0")
    for name in sorted(resources):
        h.update(b"resource\0" + name.encode() + b"\0" + hashlib.sha256(resources[name]).digest())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def fmu_token(model: str | ModelSpec, fmi_version: int, resources: Mapping[str, ResourceValue] | None = None,
              model_description_vars: Sequence[Variable] | Callable | None = None,
              sanitize: bool = False) -> str:
    """The GUID / instantiationToken build_fmu would give this build (without building)."""
    spec = model_spec(model)
    res = _read_resources(resources or {})
    table = model_variables(spec, res, model_description_vars)
    return _token(spec, fmi_version, table, _collect_sources(spec, fmi_version), res, sanitize)


def build_fmu(model: str | ModelSpec, out_dir: str | os.PathLike, fmi_version: int = 2,
              resources: Mapping[str, ResourceValue] | None = None,
              model_description_vars: Sequence[Variable] | Callable | None = None,
              guid: str | None = None, sanitize: bool = False, cc: str | None = None,
              extra_cflags: Sequence[str] = (), file_name: str | None = None,
              platforms: str | Sequence[str] | None = None) -> Path:
    """Build `<out_dir>/<model>_fmi<v>[_asan].fmu` and return its path.

    resources:              files for resources/ (name -> bytes or path to a file)
    model_description_vars: replaces the spec's variable table (a list, or a function of the
                            resources returning one)
    guid:                   explicit GUID / instantiationToken (default: content hash)
    sanitize:               compile with AddressSanitizer + UBSan (for tests; the binary then
                            needs libasan at load time)
    cc:                     C compiler (default $CC or cc) for the host binary
    platforms:              binaries to put in: None = the host, "all", or names such as
                            ["x86_64-linux", "x86_64-windows"]; [] = sources only
                            (fmu_builder/platforms.py)
    """
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    spec = model_spec(model)
    res = _read_resources(resources or {})
    table = model_variables(spec, res, model_description_vars)
    sources = _collect_sources(spec, fmi_version)
    token = guid if guid is not None else _token(spec, fmi_version, table, sources, res, sanitize)
    header, table_c = generate_c_table(spec, table, token, fmi_version)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if file_name is None:
        file_name = f"{spec.name}_fmi{fmi_version}{'_asan' if sanitize else ''}.fmu"
    fmu_path = out_dir / file_name

    with tempfile.TemporaryDirectory(prefix=f"fmu_build_{spec.name}_") as tmp:
        root = Path(tmp) / "fmu"
        src_dir = root / "sources"
        src_dir.mkdir(parents=True)
        for name, path in sources.items():
            shutil.copyfile(path, src_dir / name)
        (src_dir / "fmu_variables.h").write_text(header)
        (src_dir / "fmu_variables.c").write_text(table_c)
        c_files = sorted(name for name in os.listdir(src_dir) if name.endswith(".c"))
        if fmi_version == 3:
            (src_dir / "buildDescription.xml").write_text(build_description_xml(spec, c_files, fmi_version))
        (root / "modelDescription.xml").write_text(
            model_description_xml(spec, table, token, fmi_version, c_files if fmi_version == 2 else ()))
        for name, data in res.items():
            target = root / "resources" / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)

        flags = list(CFLAGS)
        if sanitize:
            flags = [f for f in flags if f != "-O2"] + ["-O1"] + list(SANITIZE_FLAGS)
        # ---- platform hook: binaries/<folder>/ for each platform (fmu_builder/platforms.py)
        from .platforms import compile_binaries
        compile_binaries(root / "binaries", spec.name, fmi_version, src_dir, c_files, fmi_include_dir(), flags,
                         libraries=spec.libraries, extra_cflags=extra_cflags, cc=cc, platforms=platforms,
                         sanitize=sanitize)
        # ---- end of platform hook

        tmp_fmu = Path(tmp) / file_name
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
        # whole or not at all: a reader (or the cache's manifest) never sees a part of the zip
        from numerics.files import atomic_path
        atomic_path(fmu_path, lambda dest: shutil.copyfile(tmp_fmu, dest))
    return fmu_path


def main(argv: Sequence[str] | None = None) -> int:
    """python -m fmu_builder pantograph --fmi 2 3 --out build [--resource NAME=PATH] [--sanitize]"""
    import argparse
    parser = argparse.ArgumentParser(prog="python -m fmu_builder", description=main.__doc__)
    parser.add_argument("model", help="model name (e.g. pantograph, catenary)")
    parser.add_argument("--fmi", type=int, nargs="+", choices=(2, 3), default=[2, 3])
    parser.add_argument("--out", default="build")
    parser.add_argument("--resource", action="append", default=[], metavar="NAME=PATH",
                        help="file to put into resources/ (repeatable)")
    parser.add_argument("--sanitize", action="store_true", help="AddressSanitizer + UBSan build (tests only)")
    args = parser.parse_args(argv)
    resources = {}
    for item in args.resource:
        name, sep, path = item.partition("=")
        if not sep:
            parser.error(f"--resource {item!r}: expected NAME=PATH")
        resources[name] = Path(path)
    try:
        for version in args.fmi:
            print(build_fmu(args.model, args.out, version, resources=resources, sanitize=args.sanitize))
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)       # stdout holds only the built FMUs' paths
        return 1
    return 0
