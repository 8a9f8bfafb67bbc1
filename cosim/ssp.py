"""SSP 1.0 packages of a co-simulation system: writing, schema validation, reading the
parameter sets back.  (The scenario → system mapping is ``simulation.ssp_export``; the FMU
container of a package is ``cosim.container``; the command is ``catenary-cosim export-ssp``.)

The package (a zip, written with pyssp-standard) holds

* ``SystemStructure.ssd`` — one ``System`` named after the scenario with a component
  ``catenary`` and one component per pantograph, every input, output and parameter of each
  FMU as a connector (type and unit from its modelDescription.xml), the connections

      <pantograph>.x         → catenary.x_J
      <pantograph>.F_contact → catenary.F_contact_J
      catenary.z_wire_J      → <pantograph>.z_wire
      catenary.v_wire_J      → <pantograph>.v_wire

  and the ``DefaultExperiment`` (start and stop time of the scenario run, with the OSP
  fixed-step annotation giving the communication step, read by libcosim);
* ``resources/catenary.fmu``, ``resources/pantograph.fmu`` — the FMUs built for this
  scenario (the catenary design is the catenary FMU's resource);
* ``resources/<component>.ssv`` — one parameter set per component, bound to it with a
  ``ParameterBinding``: the scenario's solver and pantograph parameters, and the start
  values of the inputs no connection drives (the pantograph's running ``speed``).  The
  vehicle inputs ``z_base`` / ``v_base`` stay unconnected at their start value 0: a
  vehicle model connects to them (docs/using-the-fmus.md).  Every component's set has the
  one name `PARAMETER_SET` (``"scenario"``): importers that merge the sets of one name
  across components into a system configuration (libcosim, Ecos) see one configuration.
* the FMUs carry the same values as their own defaults (`fmu_with_defaults`: the component's
  FMU rebuilt with the parameter values as its start values, ``resources/<component>.fmu``).
  Why: importers differ in which parameter sets they apply.  libcosim applies, by default,
  each component's first set; Ecos (ecospy 0.7) applies a set only when ``init`` is given
  its name and none otherwise — it would run the FMUs' built-in defaults (the pantograph at
  speed 0, its internal step 1 ms instead of the scenario's).  With the values in the FMUs
  the package runs the scenario in every importer, whether or not it applies the sets.

Every XML file is checked against the SSP 1.0 schemas shipped with pyssp-standard
(`validate_ssp`); the export refuses to write an invalid package.
"""
from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from numerics.files import atomic_path

__all__ = ["SspComponent", "SspSystem", "OSP_NAMESPACE", "PARAMETER_SET", "write_ssp", "validate_ssp",
           "read_connections", "read_parameter_sets", "fmu_with_defaults"]

OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET = "scenario"      # the name of every component's parameter set (see the module docstring)
_SSP_TYPES = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer",
              "Boolean": "Boolean", "String": "String"}


@dataclass
class SspComponent:
    """One FMU instance of the system.

    parameters: FMU variable name → value for its parameter set (.ssv): parameters, and
                start values of inputs no connection drives.
    """
    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)
    source: str | None = None        # path inside the package; default resources/<fmu name>


@dataclass
class SspSystem:
    name: str
    components: list[SspComponent]
    connections: list[tuple[str, str, str, str]]   # (start element, connector, end element, connector)
    start_time: float
    stop_time: float
    step_size: float                               # communication step of the fixed-step master
    description: str = ""


# ============================================================================ writing

def _fmu_variables(fmu: Path):
    from fmpy import read_model_description
    md = read_model_description(str(fmu), validate=False)
    return md, {v.name: v for v in md.modelVariables}


def _ssd_class():
    """pyssp's SSD, with two fixes of what it writes: Units before DefaultExperiment (the
    SSP 1.0 sequence), and the ``osp`` namespace declared on the root element — libcosim
    reads the children of ``osp:Algorithm`` and takes an ``xmlns:osp`` attribute there for an
    unknown algorithm."""
    from lxml import etree as ET
    from pyssp_standard.ssd import SSD

    class _SSD(SSD):
        def __write__(self):
            super().__write__()
            old = self.root
            root = ET.Element(old.tag, attrib=dict(old.attrib), nsmap={**old.nsmap, "osp": OSP_NAMESPACE})
            children = {child.tag.rsplit("}", 1)[-1]: child for child in old}
            for tag in ("System", "Enumerations", "Units", "DefaultExperiment", "Annotations"):
                if tag in children:
                    root.append(children[tag])
            ET.cleanup_namespaces(root, keep_ns_prefixes=["osp"])
            self.root = root
    return _SSD


def _value_text(typ: str, value) -> str:
    if typ == "Real":
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"parameter value {value!r} is not finite")
        return repr(v)
    if typ == "Integer":
        if isinstance(value, bool) or int(value) != value:
            raise ValueError(f"Integer parameter value {value!r} is not an integer")
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(value)


def _unit_base(unit: str) -> dict:
    from fmu_builder.build import UNITS
    return dict(UNITS.get(unit, {}))


def _start_value(typ: str, value):
    if typ in ("Integer", "Int32"):
        return int(value)
    if typ == "Boolean":
        return bool(value)
    if typ in ("Real", "Float64"):
        return float(value)
    return str(value)


def fmu_with_defaults(fmu: str | Path, values: dict, out_dir: str | Path, file_name: str | None = None,
                      cache_root=None) -> Path:
    """``fmu`` (one of ours: catenary, pantograph, carbody) rebuilt with ``values`` (variable →
    value, parameters and inputs) as its start values — in its modelDescription.xml and in the
    binary, which starts from them — with the same resources and platforms; copied to
    ``out_dir/file_name`` (default: the FMU's file name).  The build is cached (keyed by the
    FMU's bytes, the values and the builder's sources)."""
    import hashlib
    import json
    from fmu_builder.build import build_fmu, model_spec
    from fmu_builder.cache import _cached_build, _source_digest, cache_folder
    from fmu_builder.platforms import PLATFORMS

    fmu, out_dir = Path(fmu), Path(out_dir)
    md, variables = _fmu_variables(fmu)
    version = int(md.fmiVersion.split(".")[0])
    with zipfile.ZipFile(fmu) as zf:
        resources = {n[len("resources/"):]: zf.read(n) for n in zf.namelist()
                     if n.startswith("resources/") and not n.endswith("/")}
        folders = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/") and n.count("/") >= 2}
    platforms = [t for t, p in PLATFORMS.items() if p.folder(version) in folders]
    spec = model_spec(md.modelName)
    # the DefaultExperiment says how to run it: the step is the FMU's internal step (an
    # importer at the FMU's defaults then steps in whole internal steps)
    step = values.get("internal_step", md.defaultExperiment.stepSize if md.defaultExperiment else None)
    if step is not None:
        spec = dataclasses.replace(spec, default_experiment={**spec.default_experiment, "stepSize": float(step)})
    table = spec.variables(dict(resources)) if callable(spec.variables) else list(spec.variables)
    unknown = sorted(set(values) - {v.name for v in table})
    if unknown:
        raise ValueError(f"{fmu.name}: no variable {unknown[0]!r}")
    table = [dataclasses.replace(v, start=_start_value(v.type, values[v.name])) if v.name in values else v
             for v in table]
    name = file_name or fmu.name
    key = hashlib.sha256(b"\0".join([_source_digest().encode(), fmu.read_bytes(),
                                      json.dumps(sorted((k, repr(v)) for k, v in values.items())).encode()]))
    built = _cached_build(cache_folder(cache_root), f"defaults-{md.modelName}-fmi{version}-{key.hexdigest()[:20]}",
                          (name,), lambda tmp: build_fmu(spec, tmp, version, resources=resources,
                                                         model_description_vars=table, file_name=name,
                                                         platforms=platforms))
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(built / name, out_dir / name)
    return out_dir / name


def write_ssp(system: SspSystem, path: str | Path, fmu_defaults: bool = True) -> Path:
    """Write `system` as an SSP 1.0 package at `path` (schema-checked; replaced if it exists).
    fmu_defaults: put each component's FMU in rebuilt with its parameter values as defaults
    (`fmu_with_defaults`, ``resources/<component>.fmu``); False: the FMUs as given."""
    from lxml import etree as ET
    from pyssp_standard import SSP, SSV
    from pyssp_standard.common_content_ssc import Annotation, TypeBoolean, TypeInteger, TypeReal, TypeString
    from pyssp_standard.ssd import Component, Connection, Connector, DefaultExperiment, ParameterBinding, System
    from pyssp_standard.unit import BaseUnit, Unit

    SSD = _ssd_class()
    path = Path(path)
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        raise ValueError(f"component names must be unique: {names}")
    if not (system.stop_time > system.start_time and system.step_size > 0):
        raise ValueError(f"bad experiment: start {system.start_time}, stop {system.stop_time}, "
                         f"step {system.step_size}")
    infos = {c.name: _fmu_variables(c.fmu) for c in system.components}

    # Check the system against the FMUs before writing anything.
    problems = []
    for c in system.components:
        md, variables = infos[c.name]
        if md.coSimulation is None:
            problems.append(f"{c.name}: {c.fmu.name} is not a co-simulation FMU")
        for n in c.parameters:
            if n not in variables:
                problems.append(f"{c.name}: {c.fmu.name} has no variable {n!r}")
            elif variables[n].causality not in ("parameter", "input"):
                problems.append(f"{c.name}: {n!r} is a{'n' if variables[n].causality[0] in 'aeiou' else ''} "
                                f"{variables[n].causality}, not a parameter or input")
    driven = set()
    for se, sc_, ee, ec in system.connections:
        for el, con, want in ((se, sc_, "output"), (ee, ec, "input")):
            if el not in infos:
                problems.append(f"connection {se}.{sc_} -> {ee}.{ec}: no component {el!r}")
            elif con not in infos[el][1]:
                problems.append(f"connection {se}.{sc_} -> {ee}.{ec}: {el} has no variable {con!r}")
            elif infos[el][1][con].causality != want:
                problems.append(f"connection {se}.{sc_} -> {ee}.{ec}: {el}.{con} is not an {want}")
        if (ee, ec) in driven:
            problems.append(f"input {ee}.{ec} is driven by more than one connection")
        driven.add((ee, ec))
    if problems:
        raise ValueError("cannot export the system:\n  " + "\n  ".join(problems))

    with tempfile.TemporaryDirectory(prefix="ssp_export_") as tmp:
        tmp = Path(tmp)
        package = tmp / "package.ssp"
        if fmu_defaults:      # the values in the FMUs too: importers that apply no set run the scenario
            components = []
            for c in system.components:
                if c.parameters:
                    source = c.source or f"resources/{c.name}.fmu"
                    fmu = fmu_with_defaults(c.fmu, c.parameters, tmp / "fmus" / c.name, Path(source).name)
                    c = SspComponent(c.name, fmu, c.parameters, source)
                components.append(c)
            system = dataclasses.replace(system, components=components)
        ssv_files = {}
        for c in system.components:
            variables = infos[c.name][1]
            ssv_path = tmp / f"{c.name}.ssv"
            with SSV(ssv_path, mode="w") as ssv:
                ssv.ssv_elem.name = PARAMETER_SET   # one name for all (pyssp's property setter does not set it)
                units = set()
                for n, value in c.parameters.items():
                    typ = _SSP_TYPES[variables[n].type]
                    unit = variables[n].unit if typ == "Real" else None
                    ssv.add_parameter(n, typ, value=_value_text(typ, value), unit=unit)
                    typed = ssv.parameters[-1]["type_value"].parameter   # pyssp keeps unit=None
                    for key in [k for k, v in typed.items() if v is None]:
                        del typed[key]
                    if unit:
                        units.add(unit)
                for unit in sorted(units):
                    ssv.add_unit(unit, base_unit=_unit_base(unit))
            ssv_files[c.name] = ssv_path

        with SSP(package, mode="w") as ssp:
            fmus_added = {}
            for c in system.components:
                source = c.source or f"resources/{c.fmu.name}"
                if source in fmus_added and fmus_added[source] != c.fmu.resolve():
                    raise ValueError(f"two different FMUs would both be {source}")
                if source not in fmus_added:
                    target = Path(source)
                    if target.name == c.fmu.name:
                        ssp.add_file(c.fmu, str(target.parent), overwrite=True)
                    else:
                        ssp.add_file_contents(c.fmu.read_bytes(), target, overwrite=True)
                    fmus_added[source] = c.fmu.resolve()
                ssp.add_resource(ssv_files[c.name], overwrite=True)

            ssp.mark_changed()
            with SSD(ssp.get_file_temp_path("SystemStructure.ssd"), mode="w") as ssd:
                ssd.name = system.name
                ssd.version = "1.0"
                if system.description:
                    ssd.base_element.description = system.description
                ssd.top_level_metadata.generationTool = "catenary-cosim (scenarios/ssp_export.py, pyssp-standard)"
                sys_ = System(name=system.name)
                all_units = set()
                for c in system.components:
                    md, variables = infos[c.name]
                    comp = Component()
                    comp.name = c.name
                    comp.component_type = FMU_TYPE
                    comp.source = c.source or f"resources/{c.fmu.name}"
                    for v in md.modelVariables:
                        if v.causality not in ("input", "output", "parameter", "calculatedParameter"):
                            continue
                        typ = _SSP_TYPES.get(v.type)
                        if typ is None:
                            continue
                        unit = v.unit if typ == "Real" else None
                        if unit:
                            all_units.add(unit)
                        type_ = {"Real": lambda: TypeReal(unit), "Integer": lambda: TypeInteger(),
                                 "Boolean": lambda: TypeBoolean(), "String": lambda: TypeString()}[typ]()
                        comp.connectors.append(Connector(name=v.name, kind=v.causality, type_=type_))
                    if c.parameters:
                        comp.parameter_bindings = [ParameterBinding(source=f"resources/{c.name}.ssv")]
                    sys_.elements.append(comp)
                for se, sc_, ee, ec in system.connections:
                    sys_.connections.append(Connection(start_element=se, start_connector=sc_,
                                                       end_element=ee, end_connector=ec))
                ssd.system = sys_
                for unit in sorted(all_units):
                    ssd.units.add_unit(Unit(unit, base_unit=BaseUnit(_unit_base(unit))))
                de = DefaultExperiment()
                de.start_time = repr(float(system.start_time))
                de.stop_time = repr(float(system.stop_time))
                ann = Annotation(OSP_ANNOTATION)
                algorithm = ET.Element(f"{{{OSP_NAMESPACE}}}Algorithm")
                ET.SubElement(algorithm, f"{{{OSP_NAMESPACE}}}FixedStepAlgorithm",
                              baseStepSize=repr(float(system.step_size)))
                ann.add_element(algorithm)
                de.annotations.add_annotation(ann)
                ssd.default_experiment = de

        problems = validate_ssp(package)
        if problems:
            raise ValueError(f"the SSP written for {system.name!r} is not valid:\n  " + "\n  ".join(problems))
        atomic_path(path, lambda tmp: shutil.copyfile(package, tmp))   # whole or not at all
    return path


# ============================================================================ reading / checking

def validate_ssp(path: str | Path) -> list[str]:
    """Problems of the package against SSP 1.0 (empty = valid): the zip layout, every .ssd
    against SystemStructureDescription.xsd and every .ssv against
    SystemStructureParameterValues.xsd (pyssp-standard's copies), component sources and
    parameter-binding sources present in the package, connections naming declared connectors."""
    import xmlschema
    from lxml import etree as ET
    from pyssp_standard.standard import ModelicaStandard

    ns = ModelicaStandard.namespaces
    problems: list[str] = []
    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as e:
        return [f"{path}: not a zip archive ({e})"]
    with zf, tempfile.TemporaryDirectory(prefix="ssp_check_") as tmp:
        names = set(zf.namelist())
        if "SystemStructure.ssd" not in names:
            problems.append("SystemStructure.ssd missing at the package root")
        zf.extractall(tmp)
        schemas = {"ssd": xmlschema.XMLSchema11(str(ModelicaStandard.schemas["ssd11"])),
                   "ssv": xmlschema.XMLSchema10(str(ModelicaStandard.schemas["ssv"]))}
        for name in sorted(names):
            kind = Path(name).suffix[1:]
            if kind not in schemas:
                continue
            file = Path(tmp) / name
            for error in schemas[kind].iter_errors(str(file)):
                problems.append(f"{name}: {error.reason} (at {error.path})")
            if kind != "ssd":
                continue
            root = ET.parse(str(file)).getroot()
            connectors = {}
            for comp in root.iterfind(".//ssd:Component", ns):
                cname = comp.get("name")
                source = comp.get("source", "")
                if source not in names:
                    problems.append(f"{name}: component {cname!r} source {source!r} not in the package")
                connectors[cname] = {c.get("name"): c.get("kind") for c in comp.iterfind("ssd:Connectors/ssd:Connector", ns)}
                for binding in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", ns):
                    src = binding.get("source")
                    if src is not None and (Path(name).parent / src).as_posix() not in names:
                        problems.append(f"{name}: component {cname!r} parameter binding {src!r} not in the package")
            for con in root.iterfind(".//ssd:Connection", ns):
                for el, c in ((con.get("startElement"), con.get("startConnector")),
                              (con.get("endElement"), con.get("endConnector"))):
                    if el is not None and c not in connectors.get(el, {}):
                        problems.append(f"{name}: connection names {el}.{c}, which is not a declared connector")
    return problems


def read_parameter_sets(path: str | Path) -> dict[str, dict[str, tuple[str, str]]]:
    """component → {variable: (SSP type, value text)} from the parameter bindings of the
    package's SystemStructure.ssd (files in the package or inline values)."""
    from lxml import etree as ET
    from pyssp_standard.standard import ModelicaStandard
    ns = ModelicaStandard.namespaces
    out: dict[str, dict[str, tuple[str, str]]] = {}
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
        for comp in root.iterfind(".//ssd:Component", ns):
            values = out.setdefault(comp.get("name"), {})
            for binding in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", ns):
                if binding.get("source"):
                    pset = ET.fromstring(zf.read(binding.get("source")))
                else:
                    pset = binding.find("ssd:ParameterValues/ssv:ParameterSet", ns)
                    if pset is None:
                        continue
                for p in pset.iterfind("ssv:Parameters/ssv:Parameter", ns):
                    typed = p[0]
                    values[p.get("name")] = (ET.QName(typed).localname, typed.get("value"))
    return out


def read_connections(path: str | Path) -> list[tuple[str, str, str, str]]:
    """The package's connections as (start element, connector, end element, connector), in the
    order of its SystemStructure.ssd (as SspSystem.connections)."""
    from lxml import etree as ET
    from pyssp_standard.standard import ModelicaStandard
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    return [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in root.iterfind(".//ssd:Connection", ModelicaStandard.namespaces)]
