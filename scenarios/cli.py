"""catenary-cosim: command-line interface (mirrors simulation.run, the runner and the studies).

Every input is checked before any work: a bad value ends with exit code 2 and one line naming
where it came from (file and field, or option), the value and what is allowed.
"""
from __future__ import annotations

import argparse
import json
import re
import signal
import sys
from pathlib import Path

from numerics import defaults as D

from .scenario import ScenarioError, load_scenario, scenario_path

HERE = Path(__file__).resolve().parent

# what `catenary-cosim --help` says (the module docstring above is for readers of the code)
DESCRIPTION = """\
Pantograph-catenary interaction: run a scenario through the catenary and pantograph FMUs
(co-simulation) or the monolithic reference solver, and evaluate it as EN 50318 does.
`catenary-cosim COMMAND --help` explains each command.  Every input is checked before any
work: a bad value ends with exit code 2 and one line naming the option or the file's field,
the value and what is allowed; a run that fails (not converged, non-finite) ends with exit 1."""


def _scenario_help() -> str:
    """The positional SCENARIO's help: the bundled names, read from the scenarios folder."""
    from .scenario import BUNDLED
    return "a scenario file (TOML) or the name of a bundled scenario: " + ", ".join(BUNDLED)


SCENARIO_HELP = _scenario_help()

# command-line option → scenario field it overrides (checked by the same rules as the file)
RUN_OVERRIDES = {"kappa": "catenary.droppers.kappa", "law": "catenary.droppers.law",
                 "algorithm": "run.algorithm", "time_step": "run.time_step",
                 "coupling": "cosim.coupling", "communication_step": "cosim.communication_step",
                 "fmi": "cosim.fmi_version"}


def _overrides(args, table=RUN_OVERRIDES) -> dict:
    return {fp: (getattr(args, opt), f"option --{opt.replace('_', '-')}")
            for opt, fp in table.items() if getattr(args, opt, None) is not None}


def _gate(args, mode: str) -> dict:
    """The resource budget of the gate: --max-memory or the default."""
    if getattr(args, "max_memory", None) is None:
        return {"mode": mode}
    from simulation.budget import parse_size
    try:
        limit = parse_size(args.max_memory)
    except ValueError as e:
        raise ScenarioError("", "--max-memory", args.max_memory, str(e)) from None
    return {"mode": mode, "max_memory": limit, "memory_origin": "--max-memory"}


def _run(args) -> int:
    from . import runner
    out = runner.check_result_dir(Path(args.out)) if args.out else None
    sc = load_scenario(scenario_path(args.scenario), _overrides(args), **_gate(args, args.mode))
    try:
        r, summary = runner.run_scenario(sc, args.mode, progress=not args.json)
    except (RuntimeError, OSError) as e:  # not converged, an FMU error, no room for the series: exit 1
        if not runner.run_failure(e):
            raise
        print(runner.failure_line(sc, args.mode, e), file=sys.stderr)
        return 1
    bad = runner.not_finite(r, summary)
    if bad is not None:                   # garbage is not a result: no table, nothing written
        print(runner.not_finite_line(sc, args.mode, bad), file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2) if args.json else runner.statistics_table(summary), flush=True)
    from simulation.discretisation import warning_line
    warning = warning_line(summary)
    if warning is not None:               # issue 23 item 6: a result says how accurate it is
        print(warning, file=sys.stderr, flush=True)
    return runner.save_run(out, sc, r, summary) if out is not None else 0


def _validate(args) -> int:
    from evaluation.en50318 import validation_rows, validation_table
    from simulation.case import with_overrides

    from . import runner
    all_ok = True
    report = []
    for name in ("en50318_250", "en50318_300"):
        sc = load_scenario(HERE / f"{name}.toml", _overrides(args, {"law": "catenary.droppers.law"}),
                           **_gate(args, args.mode))
        speed = sc.evaluation.speed_class_kmh
        summaries = []
        for kappa in (sc.catenary.droppers.kappa, 0.0):
            s = with_overrides(sc, kappa=kappa)
            try:
                r, summary = runner.run_scenario(s, args.mode, progress=not args.json)
            except (RuntimeError, OSError) as e:  # not converged, an FMU error, no room: exit 1
                if not runner.run_failure(e):
                    raise
                print(runner.failure_line(s, f"{args.mode}, κ = {kappa:g}", e), file=sys.stderr)
                return 1
            bad = runner.not_finite(r, summary)
            if bad is not None:
                print(runner.not_finite_line(s, f"{args.mode}, κ = {kappa:g}", bad), file=sys.stderr)
                return 1
            summaries.append(summary)
            if args.no_kappa0:
                summaries.append(None)
                break
        rows = validation_rows(summaries[0], speed, summaries[1])
        all_ok &= all(r[5] for r in rows)
        if args.json:
            report.append({"speed_class_kmh": speed, "kappa": sc.catenary.droppers.kappa, "rows": [
                dict(zip(("quantity", "ours", "low", "high", "paper_table2", "in_range", "ours_kappa0"), r))
                for r in rows]})
            continue
        print(validation_table(rows, speed, sc.catenary.droppers.kappa))
        print()
    if args.json:
        print(json.dumps({"all_in_range": bool(all_ok), "speeds": report}, indent=2))
    else:
        print("all quantities inside the EN 50318 ranges" if all_ok else "SOME QUANTITIES OUTSIDE THE EN 50318 RANGES")
    return 0 if all_ok else 1


def _schedule(args) -> int:
    from catenary_model.statics import dropper_schedule, form_find
    from simulation.case import has_overlaps, line_design
    sc = load_scenario(scenario_path(args.scenario))
    print(f"Dropper schedule of {sc.name}")
    if has_overlaps(sc):
        # each section is anchored on its own and its wire rises out of running in the overlaps:
        # every section's schedule as built (dz: the rise and any deviation, at each dropper)
        line = line_design(sc)
        for k in range(line.section_count):
            d = line.section_design(k)
            x0 = line.section_x0(k)
            print(f"\nsection {k + 1} of {line.section_count}: masts {x0:g} to {x0 + d.length:g} m of the line "
                  f"(x below from its first mast; overlaps of {line.geometry.spans} spans, rise "
                  f"{line.geometry.rise:g} m at the anchors)")
            _print_schedule(form_find(d), dropper_schedule)
        return 0
    st = form_find(sc.catenary)
    if sc.line_sections > 1:
        # a line repeats the section; a deviation profile along it makes each section's cut differ
        print(f"(one section of the line's {sc.line_sections}: "
              + ("every section is cut alike)" if sc.catenary.contact_irregularity is None else
                 "the first; the deviation profile runs along the line, so each section's droppers are cut "
                 "to its own part of it)"))
    _print_schedule(st, dropper_schedule)
    return 0


def _print_schedule(st, dropper_schedule) -> None:
    print(dropper_schedule(st))
    print("messenger sag per span [m]: " + ", ".join(f"{s:.4f}" for s in st.messenger_sag))
    print("steady-arm loads [N]: " + ", ".join(f"{s:.1f}" for s in st.steady_arm_force))
    print("messenger support reactions [N]: " + ", ".join(f"{s:.1f}" for s in st.messenger_support_force))
    print(f"total weight carried [N]: {st.total_weight:.2f}")


def _build(args) -> int:
    from fmu_builder.cache import build_fmus, build_line_fmus
    from simulation.case import is_line, line_fmu_source, section_system, solver_options

    from fmu_builder.build import BuildError
    from fmu_builder.platforms import resolve_platforms

    from .runner import check_output_dir
    check_output_dir(Path(args.out))
    try:
        resolve_platforms(args.platforms)
    except BuildError as e:
        raise ScenarioError("", "--platforms", args.platforms, str(e)) from None
    sc = load_scenario(scenario_path(args.scenario))
    from simulation.overlap_check import check_mode
    check_mode(sc, sc.path, "cosim")        # what the FMUs take
    versions = [args.fmi] if args.fmi else [2, 3]
    window, system = None, None
    if is_line(sc):          # a line: its moving window (or, without [moving_window], the whole line)
        window, system = line_fmu_source(sc)
    else:
        system = section_system(sc)
    try:
        for v in versions:
            out = Path(args.out) if args.fmi else Path(args.out) / f"fmi{v}"
            paths = build_line_fmus(window, solver_options(sc), out, v, platforms=args.platforms) if window \
                else build_fmus(system, solver_options(sc), out, v, platforms=args.platforms)
            for p in paths:
                print(p)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def _export_ssp(args) -> int:
    import importlib.util
    import math
    missing = [m for m in ("pyssp_standard", "lxml") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"error: export-ssp needs the 'interop' extra ({', '.join(missing)} not installed): "
              f"python3 -m pip install -e \".[interop]\"", file=sys.stderr)
        return 2
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise ScenarioError("", "--t-end", args.t_end, "a stop time > 0 s")
    out = Path(args.output)
    if out.is_dir() or (out.parent.exists() and not out.parent.is_dir()):
        raise ScenarioError("", "--output", str(out), "a file path for the .ssp package (not a folder)")
    from .runner import check_output_file
    check_output_file(out, "--output")
    from simulation.ssp_export import export_ssp
    sc = load_scenario(scenario_path(args.scenario), _overrides(args, {"communication_step": "cosim.communication_step"}))
    from simulation.overlap_check import check_mode
    check_mode(sc, sc.path, "cosim")        # what the FMUs take
    out = export_ssp(sc, args.output, args.fmi, args.t_end, None,
                     warn=lambda m: print(f"warning: {m}", file=sys.stderr), connections=args.connections)
    print(out)
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("catenary-cosim")
    except PackageNotFoundError:
        return "(not installed)"


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's rule for bad input: one line on stderr, exit code 2 (argparse
    prints the usage and the message, 4-9 lines); --help is unchanged.  Every subcommand's
    parser is of this class (``add_subparsers(parser_class=...)``)."""

    def error(self, message):
        line = _one_line(message)
        self.exit(2, f"error: {line}\n" if line.startswith(("option ", "argument ")) else f"error: {self.prog}: {line}\n")


_ARGUMENT_ERROR = re.compile(r"argument (?P<arg>.+?): (?:invalid choice: (?P<choice>.+) \(choose from (?P<choices>.*)\)"
                             r"|invalid (?P<type>\S+) value: (?P<value>.+))", re.S)
_TYPE_WORDS = {"float": "a number", "int": "an integer"}


def _one_line(message: str, limit: int = 200) -> str:
    """argparse's message as the line ``option --x = 'v' is not allowed: ...`` for a value it
    refused (a choice, a type), else ``argument ...: <argparse's message>`` folded to one line;
    an echoed value is cut at ``limit`` characters."""
    def short(v):
        return v if len(v) <= limit else v[:limit] + f"… ({len(v)} characters)"
    m = _ARGUMENT_ERROR.fullmatch(message)
    if m is None:
        return short(" ".join(message.split()))
    name = m["arg"].split("/")[-1]
    where = f"option {name}" if name.startswith("-") else f"argument {name}"
    if m["choice"] is not None:
        return f"{where} = {short(m['choice'])} is not allowed: one of {m['choices']}"
    return f"{where} = {short(m['value'])} is not allowed: {_TYPE_WORDS.get(m['type'], 'a ' + m['type'] + ' value')}"


class _VersionAction(argparse.Action):
    """--version, looked up only when asked (importlib.metadata costs a run ≈ 20–90 ms)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0,
                         help=help or "show the program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser, every subcommand's options (built without running anything:
    tests/test_cli_abuse.py walks it so that no option enters without its bad-input tests)."""
    ap = OneLineParser(prog="catenary-cosim", description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    r = sub.add_parser("run", help="run a scenario and print the EN 50318 statistics")
    r.add_argument("scenario", help=SCENARIO_HELP)
    r.add_argument("--mode", choices=D.MODES, default="cosim",
                   help="cosim: through the catenary and pantograph FMUs (compiled and cached on first "
                        "use); monolithic: the Python reference solver, no FMUs (default: %(default)s)")
    r.add_argument("--out", metavar="DIR",
                   help="folder for summary.json, timeseries.csv and the PNG plots, written whole or not at "
                        "all (default: none, only the table is printed)")
    r.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    r.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=None,
                   help="FMI version of the FMUs, cosim only (default: the scenario's [cosim] fmi_version, "
                        f"else {D.FMI_VERSION})")
    r.add_argument("--coupling", choices=D.COUPLINGS, default=None,
                   help="co-simulation coupling scheme, docs/coupling.md (default: the scenario's [cosim] "
                        f"coupling, else {D.COUPLING})")
    r.add_argument("--communication-step", type=float, default=None, metavar="H",
                   help="co-simulation communication step [s] (default: the scenario's [cosim] "
                        "communication_step; 0.001–0.002 s in the bundled ones)")
    r.add_argument("--kappa", type=float, default=None, metavar="K",
                   help="dropper residual compressive stiffness κ, a fraction of the tensile stiffness, "
                        "0..1 [-] (default: the scenario's [catenary.droppers] kappa; 0.01 in the bundled ones)")
    r.add_argument("--law", choices=D.DROPPER_LAWS, default=None,
                   help="dropper law, docs/physics.md (default: the scenario's [catenary.droppers] law; "
                        "continuous in the bundled ones)")
    r.add_argument("--algorithm", choices=D.ALGORITHMS, default=None,
                   help="dropper non-linearity solver: MK stiffness correction, MI iterated forces (default: "
                        "the scenario's [run] algorithm; MK in the bundled ones)")
    r.add_argument("--time-step", type=float, default=None, metavar="h",
                   help="Newmark time step of the catenary [s] (default: the scenario's [run] time_step; "
                        "0.001–0.002 s in the bundled ones)")
    r.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="refuse runs estimated above SIZE, in bytes or with a unit K, M, G, T (binary: 8G = 8 GiB; "
                        "default: half of the machine's memory)")
    r.set_defaults(func=_run)
    v = sub.add_parser("validate", help="EN 50318 validation at 250 and 300 km/h")
    v.add_argument("model", choices=["en50318"],
                   help="the reference model to validate against (only en50318: the bundled en50318_250 "
                        "and en50318_300 scenarios)")
    v.add_argument("--mode", choices=D.MODES, default="monolithic",
                   help="monolithic: the Python reference solver; cosim: through the FMUs "
                        "(default: %(default)s)")
    v.add_argument("--law", choices=D.DROPPER_LAWS, default=None,
                   help="dropper law, docs/physics.md (default: the scenarios' own, continuous)")
    v.add_argument("--no-kappa0", action="store_true",
                   help="skip the κ = 0 comparison column (halves the run time)")
    v.add_argument("--json", action="store_true", help="print the rows as JSON (full precision)")
    v.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="refuse runs estimated above SIZE, in bytes or with a unit K, M, G, T (binary: 8G = 8 GiB; "
                        "default: half of the machine's memory)")
    v.set_defaults(func=_validate)
    s = sub.add_parser("schedule", help="print the dropper schedule from the form-finding")
    s.add_argument("scenario", help=SCENARIO_HELP)
    s.set_defaults(func=_schedule)
    b = sub.add_parser("build-fmus", help="compile catenary.fmu and pantograph.fmu")
    b.add_argument("--scenario", default="en50318_300", metavar="SCENARIO",
                   help="the scenario whose catenary design catenary.fmu carries (file or bundled name; "
                        "default: %(default)s)")
    b.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=None,
                   help="build only this FMI version into DIR (default: both, into DIR/fmi2 and DIR/fmi3)")
    b.add_argument("--out", default="build/fmus", metavar="DIR",
                   help="folder for the FMUs (default: %(default)s)")
    b.add_argument("--platforms", default=None, metavar="LIST",
                   help="binaries to include: 'host' (default), 'all', or a comma-separated list of "
                        "x86_64-linux, aarch64-linux, x86_64-windows, x86_64-darwin, aarch64-darwin "
                        "(docs/platforms.md)")
    b.set_defaults(func=_build)
    e = sub.add_parser("export-ssp", help="write the scenario's co-simulation system as an SSP 1.0 package")
    e.add_argument("scenario", help=SCENARIO_HELP)
    e.add_argument("-o", "--output", default="system.ssp", metavar="FILE",
                   help="package to write (default: %(default)s)")
    e.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=2,
                   help="FMI version of the packaged FMUs (default 2; libcosim runs FMI 2 only)")
    e.add_argument("--t-end", type=float, default=None, metavar="T",
                   help="stop time of the package's default experiment [s] (default: when the last pantograph "
                        "reaches the end of the line, plus the scenario's [run] extra_time)")
    e.add_argument("--communication-step", type=float, default=None, metavar="H",
                   help="fixed communication step [s] (default: the scenario's [cosim] communication_step)")
    e.add_argument("--connections", choices=("implicit", "explicit"), default="implicit",
                   help="implicit (default): each FMU solves the contact of every step with the other's law of "
                        "it, exact in a plain fixed-step importer at the FMUs' step; explicit: force and "
                        "displacement only, held over a step (docs/coupling.md, \"Implicit contact in a plain "
                        "importer\")")
    e.set_defaults(func=_export_ssp)
    from . import study_commands
    study_commands.add_parsers(sub)
    from .evaluate import add_parser as add_evaluate_parser
    add_evaluate_parser(sub)
    from .elasticity_command import add_parser as add_elasticity_parser
    add_elasticity_parser(sub)
    from sweeps.cli import add_parser as add_sweep_parser
    add_sweep_parser(sub)
    ap.add_argument("--version", action=_VersionAction)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .runner import OutputError
    previous = _on_sigterm()
    try:
        D.check_cache_folder()      # every command builds or reads the cache: its folder first, before work
        return args.func(args)
    except (ScenarioError, OutputError, D.CacheFolderError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (SIGINT): stopped; no result was written, an --out folder keeps its previous content",
              file=sys.stderr)
        return 130
    except Terminated:
        print("terminated (SIGTERM): stopped; no result was written, an --out folder keeps its previous content",
              file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class Terminated(BaseException):
    """SIGTERM, raised where the program is so that every clean-up runs (as for Ctrl-C)."""


def _on_sigterm():
    """SIGTERM ends the command like Ctrl-C does (temporary folders removed, exit 143); only in
    the main thread (signal handlers cannot be set elsewhere)."""
    import threading
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise Terminated()
    return signal.signal(signal.SIGTERM, handler)


if __name__ == "__main__":
    sys.exit(main())
