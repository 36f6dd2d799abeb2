"""The ``mimetic`` command: wires config -> data -> algorithm -> run directory.

Options of each experiment, trainer and benchmark are generated from its config dataclass
(with tyro), so every flag, default and help line lives in exactly one place.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path

from mimetic import __version__
from mimetic.core.fileio import NoSpaceError
from mimetic.core.locks import LockTimeout
from mimetic.peers import PeerFailed
from mimetic.registry import BENCHMARKS, EXPERIMENTS, EXPERTS, RECORDERS, TRAINERS, Entry

USAGE = """\
usage: mimetic COMMAND NAME [OPTIONS]

Learn robot behaviour from demonstrations.

commands:
  run EXPERIMENT   run a registered experiment end to end      (mimetic run --list)
  train ALGO       train one algorithm on a built-in problem   (mimetic train --list)
  bench NAME       run a benchmark and print its figures       (mimetic bench --list)
  check-expert ENV measure an expert before it teaches: return, recovery from forced
                   mistakes, predictability of its labels (mimetic check-expert --list)
  record NAME      record demonstrations into a store          (mimetic record --list)
  data info FILE   summarise a demonstration store (HDF5, robomimic layout)
  data check FILE  check a demonstration store; exit 1 and list problems if damaged
  data import|export SOURCE OUT [--format robomimic|zarr|minari|lerobot]
                   robomimic, diffusion_policy zarr, Minari and LeRobot datasets in and
                   out of the store (import detects the format of zarr/Minari/LeRobot dirs)
  sweep EXPERIMENT --grid KEY=JSON_LIST [--grid ...] [--random N] [OPTIONS]
                   run an experiment over a grid of settings: one run directory per cell,
                   one combined table (mimetic sweep --help)
  report RUN...    an HTML report of one run (RUN/report.html) or of several side by side

  mimetic COMMAND NAME --help   shows every option of NAME, from its config dataclass.
  Each run writes a run directory (config.json, provenance.json, metrics.csv,
  summary.json, summary.md, plots/, report.html) under ./runs or $MIMETIC_RUNS;
  --out-root changes it. A study saves each finished cell (cells/); --resume RUN_DIR
  finishes an interrupted one.

options:
  -h, --help       show this message
  --version        print the version
  --debug          (anywhere) show the traceback of an error; also MIMETIC_DEBUG=1
"""

TABLES: dict[str, tuple[str, dict[str, Entry]]] = {
    "run": ("experiments", EXPERIMENTS),
    "train": ("algorithms", TRAINERS),
    "bench": ("benchmarks", BENCHMARKS),
    "check-expert": ("experts", EXPERTS),
    "record": ("recorders", RECORDERS),
}


def _listing(command: str) -> str:
    kind, table = TABLES[command]
    width = max(len(name) for name in table)
    lines = [f"{kind} (mimetic {command} NAME):"]
    lines += [f"  {name:<{width}}  {entry.summary}" for name, entry in table.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args or bool(os.environ.get("MIMETIC_DEBUG"))
    args = [a for a in args if a != "--debug"]
    if not args or args[0] in ("-h", "--help"):
        print(USAGE)
        for command in TABLES:
            print(_listing(command) + "\n")
        return 0
    if args[0] == "--version":
        print(f"mimetic {__version__}")
        return 0
    command, rest = args[0], args[1:]
    if command == "data":
        return _data(rest)
    if command == "report":
        return _report(rest)
    if command == "sweep":
        return _sweep(rest, debug)
    if command not in TABLES:
        print(f"mimetic: unknown command {command!r}; expected one of "
              f"{', '.join(TABLES)}\n\n{USAGE}", file=sys.stderr)
        return 2
    _, table = TABLES[command]
    if not rest or rest[0] in ("--list", "-l", "-h", "--help"):
        print(_listing(command))
        return 0 if rest else 2
    name = rest[0]
    config, code = parse_command(command, name, rest[1:], debug)
    if config is None:
        return code

    from mimetic.reporting.runs import created_count, mark_failed

    before = created_count()
    try:
        result = table[name].load_run()(config)
    except (ValueError, FileNotFoundError, KeyError, ImportError, PeerFailed, NoSpaceError,
            LockTimeout) as error:
        return _failed(f"mimetic {command} {name}", error, before, debug,
                       "--debug shows the traceback")
    except BaseException as error:  # a bug or an interrupt: mark the run, keep the traceback
        mark_failed(before, error)
        _write_reports(before)
        raise
    reports = _write_reports(before)
    if result is not None:
        what = "store" if Path(result).suffix in (".hdf5", ".h5") else "run directory"
        print(f"{what}: {result}")
    for report in reports:
        print(f"report: {report}")
    return 0


def parse_command(command: str, name: str, args: Sequence[str],
                  debug: bool = False) -> tuple[object | None, int]:
    """What ``mimetic COMMAND NAME ARGS...`` would run, and nothing more: NAME's default
    config (or the one ``--resume RUN_DIR`` stored) with ARGS applied by tyro and checked by
    the configs' ``__post_init__``, with exit status 0; or, for a bad name, option, value or
    combination, ``(None, 2)`` after saying what is wrong (and the fix) in two lines on
    stderr. Nothing runs and nothing is written; ``-h``/``--help`` prints NAME's options and
    exits (SystemExit 0). :func:`main` runs the config this returns."""
    _, table = TABLES[command]
    if name not in table:
        print(f"mimetic {command}: unknown name {name!r}; expected one of "
              f"{', '.join(table)}", file=sys.stderr)
        return None, 2
    from mimetic.reporting.runs import created_count

    entry, prog = table[name], f"mimetic {command} {name}"
    try:
        default = _resumed_default(entry.load_config(), args)
        config = _parse_options(type(default), default, list(args), prog, entry.summary)
    except (ValueError, FileNotFoundError, KeyError, ImportError) as error:
        return None, _failed(prog, error, created_count(), debug, "--debug shows the traceback")
    return config, 0 if config is not None else 2


def _failed(prefix: str, error: BaseException, before: int, debug: bool, hint: str) -> int:
    """An expected error (bad input, a missing file or extra): mark the run directories the
    command created as failed, write their reports, say what went wrong in two lines and
    return exit status 2 (or re-raise with ``--debug``)."""
    from mimetic.reporting.runs import mark_failed

    failed = mark_failed(before, error)
    _write_reports(before)
    if debug:
        raise error
    where = "".join(f"\n(run directory {p} marked failed)" for p in failed)
    print(f"{prefix}: {_with_extra(error)}{where}\n({hint})", file=sys.stderr)
    return 2


def _resume_argument(args: Sequence[str]) -> str | None:
    """The RUN_DIR of ``--resume RUN_DIR`` (or ``--resume=RUN_DIR``) in ``args``, if any."""
    for index, arg in enumerate(args):
        if arg == "--resume" and index + 1 < len(args):
            return args[index + 1]
        if arg.startswith("--resume="):
            return arg.partition("=")[2]
    return None


def _resumed_default(default: object, args: Sequence[str]) -> object:
    """With ``--resume RUN_DIR``, the configuration stored in RUN_DIR (the flags given
    beside it apply on top; the study refuses those that would change its figures)."""
    import dataclasses

    from mimetic.reporting.study import RunOptions, stored_config

    folder = _resume_argument(args)
    options = getattr(default, "run", None)
    if folder is None or not isinstance(options, RunOptions):
        return default
    try:
        stored = stored_config(type(default), folder)
    except FileNotFoundError:
        raise
    except OSError as error:  # a path the system refuses outright (too long, a loop, ...)
        raise ValueError(f"--resume {folder[:80]}: cannot be read ({error.strerror}); pass "
                         "a run directory that `mimetic run` created") from None
    return dataclasses.replace(stored, run=dataclasses.replace(stored.run, resume=folder))


def _with_extra(error: BaseException) -> str:
    """The error's message; for a missing optional module without its own hint, the extra
    that installs it."""
    from mimetic.core.extras import MODULE_EXTRAS

    text = str(error)
    name = (getattr(error, "name", None) or "").split(".")[0]
    if isinstance(error, ImportError) and name in MODULE_EXTRAS and "mimetic[" not in text:
        text += ("; this part needs the optional extra: pip install "
                 f"\"mimetic[{MODULE_EXTRAS[name]}]\"")
    return text


def _write_reports(since: int) -> list[Path]:
    """``report.html`` in every run directory the command created; a report that cannot be
    written is a one-line warning, never the command's failure."""
    from mimetic.reporting.html import write_run_report
    from mimetic.reporting.runs import created_since

    written = []
    for folder in created_since(since):
        try:
            written.append(write_run_report(folder))
        except Exception as error:  # the run's own files are what matter; say and go on
            print(f"mimetic: could not write {folder / 'report.html'}: {error}",
                  file=sys.stderr)
    return written


_SWEEP_USAGE = """usage: mimetic sweep EXPERIMENT --grid KEY=JSON_LIST [--grid KEY=JSON_LIST ...]
                     [--random N] [--sweep-seed S] [--resume SWEEP_DIR] [OPTIONS]
  Runs EXPERIMENT once per point of the grid (the product of the lists), each cell in its
  own run directory under one sweep directory, then writes the combined table.
  KEY: a dotted option of the experiment's config (mimetic run EXPERIMENT --help lists
       them with dashes: --learner.trainer.steps is KEY learner.trainer.steps); run
       options may be named flat (seed=[0,1,2]).
  JSON_LIST: the values, e.g. '[500, 1000]'; a tuple option takes a list per value:
       'horizons=[[25, 50], [25, 100]]'.
  --random N       N cells drawn without replacement from the grid (--sweep-seed S)
  --resume DIR     finish an interrupted sweep (finished cells are kept, an interrupted
                   cell resumes its saved cells)
  OPTIONS          options of EXPERIMENT applied to every cell (--workers, --quick, ...)
  Every cell's options are checked before the first cell runs."""


def _sweep(rest: list[str], debug: bool) -> int:
    """``mimetic sweep EXPERIMENT --grid KEY=JSON_LIST ...``."""
    from mimetic.reporting.runs import created_count, mark_failed
    from mimetic.reporting.study import RunOptions
    from mimetic.reporting.sweep import parse_grid, run_sweep

    if not rest or rest[0] in ("-h", "--help"):
        print(_SWEEP_USAGE + "\n\n" + _listing("run"))
        return 0 if rest else 2
    name, args = rest[0], rest[1:]
    if name not in EXPERIMENTS:
        print(f"mimetic sweep: unknown experiment {name!r}; expected one of "
              f"{', '.join(EXPERIMENTS)}", file=sys.stderr)
        return 2
    grid_specs: list[str] = []
    values: dict[str, str] = {}
    passed: list[str] = []
    items = iter(args)
    for arg in items:
        flag, eq, inline = arg.partition("=")
        if flag in ("--grid", "--random", "--sweep-seed", "--resume"):
            value = inline if eq else next(items, None)
            if value is None:
                print(f"mimetic sweep: {flag} needs a value\n{_SWEEP_USAGE}", file=sys.stderr)
                return 2
            if flag == "--grid":
                grid_specs.append(value)
            else:
                values[flag] = value
        else:
            passed.append(arg)
    entry = EXPERIMENTS[name]
    before = created_count()
    try:
        default = entry.load_config()
        if not isinstance(getattr(default, "run", None), RunOptions):
            raise ValueError(f"{name} has no run options and cannot be swept")
        base = _parse_options(type(default), default, passed, f"mimetic sweep {name}",
                              entry.summary)
        if base is None:
            return 2
        try:
            random = int(values.get("--random", "0"))
            seed = int(values.get("--sweep-seed", "0"))
        except ValueError:
            raise ValueError("--random and --sweep-seed: expected integers") from None
        folder = run_sweep(name, entry.load_run(), base, parse_grid(grid_specs), random,
                           seed, values.get("--resume"))
    except (ValueError, FileNotFoundError, KeyError, ImportError, PeerFailed, NoSpaceError,
            LockTimeout) as error:
        return _failed(f"mimetic sweep {name}", error, before, debug,
                       "mimetic sweep --help shows the grammar; --debug the traceback")
    except BaseException as error:
        mark_failed(before, error)
        _write_reports(before)
        raise
    for report in _write_reports(before):
        if report.parent == folder:
            print(f"report: {report}")
    print(f"sweep directory: {folder}")
    return 0


_REPORT_USAGE = """usage: mimetic report RUN [RUN...] [--out FILE.html]
  one run: (re)writes RUN/report.html; several: one page comparing them side by side
  (default --out: ./compare-<first>-and-<n>-more.html)"""


def _report(rest: list[str]) -> int:
    """``mimetic report RUN [RUN...] [--out FILE]``."""
    from mimetic.reporting.html import ReportError, write_comparison_report, write_run_report

    if not rest or rest[0] in ("-h", "--help"):
        print(_REPORT_USAGE)
        return 0 if rest else 2
    out: str | None = None
    runs: list[str] = []
    args = iter(rest)
    for arg in args:
        if arg == "--out":
            out = next(args, None)
            if out is None:
                print("mimetic report: --out needs a file name (e.g. --out compare.html)",
                      file=sys.stderr)
                return 2
        elif arg.startswith("--out="):
            out = arg.split("=", 1)[1]
        elif arg.startswith("-"):
            print(f"mimetic report: unknown option {arg!r}\n{_REPORT_USAGE}", file=sys.stderr)
            return 2
        else:
            runs.append(arg)
    if not runs:
        print(f"mimetic report: no run directory given\n{_REPORT_USAGE}", file=sys.stderr)
        return 2
    try:
        if len(runs) == 1 and out is None:
            target = write_run_report(runs[0])
        else:
            first = Path(runs[0]).name
            target = write_comparison_report(
                runs, out or f"compare-{first}-and-{len(runs) - 1}-more.html")
    except (ReportError, OSError) as error:
        print(f"mimetic report: {error}", file=sys.stderr)
        return 2
    print(f"report: {target}")
    return 0


def _parse_options(kind: type, default: object, args: list[str], prog: str,
                   summary: str) -> object | None:
    """The config from ``args`` (tyro); a parse error is printed as two lines (the problem,
    then the fix) instead of tyro's box, and None returned (exit code 2)."""
    import contextlib
    import io

    import tyro

    if any(a in ("-h", "--help") for a in args):
        return tyro.cli(kind, default=default, args=args, prog=prog, description=summary)
    from mimetic.core.configs import cli_flags, nan_fields

    captured = io.StringIO()
    hint = f"{prog} --help lists every option"
    try:
        with contextlib.redirect_stderr(captured):
            config = tyro.cli(kind, default=default, args=args, prog=prog, description=summary)
    except SystemExit as exit_:
        if exit_.code in (0, None):
            print(captured.getvalue(), end="")
            raise
        problem, fix = condense_parse_error(captured.getvalue())
        problem = _naming_the_flag(problem, kind)
        print(f"{prog}: {problem}\n{f'{fix} ({hint})' if fix else hint}", file=sys.stderr)
        return None
    # configs that do not call check_choices (which refuses nan) in __post_init__ are
    # checked here, so no option takes nan from the command line
    nan = nan_fields(config)
    if nan:
        flag = cli_flags(kind).get(nan[0], nan[0])
        print(f"{prog}: {flag}: expected a number, got nan\n{hint}", file=sys.stderr)
        return None
    return config


def _naming_the_flag(problem: str, kind: type) -> str:
    """tyro's ``error parsing PREFIX: FIELD: ...`` for a ValueError from a config's
    ``__post_init__`` (PREFIX: the nested config's dotted name, or the class name at the top)
    as ``--FLAG: ...``, the option to change; other problems unchanged."""
    import re

    from mimetic.core.configs import cli_flags

    match = re.fullmatch(r"error parsing ([\w.]+): ([\w.]+): (.*)", problem, re.DOTALL)
    if match is None:
        return problem
    prefix, field, rest = match.groups()
    flag = cli_flags(kind).get(field if prefix == kind.__name__ else f"{prefix}.{field}")
    return f"{flag}: {rest}" if flag else problem


_BOX = "\u2502\u256d\u2570\u256e\u256f\u2500 "


def condense_parse_error(text: str) -> tuple[str, str]:
    """tyro's boxed parse error -> (problem, fix): the box's message joined on one line, and
    the suggested or expected option (``Perhaps you meant`` / ``Argument helptext``)."""
    sections: list[list[str]] = [[]]
    for raw in text.splitlines():
        line = raw.strip().strip(_BOX).strip()
        if line and set(line) <= set(_BOX + "-"):
            line = ""
        if raw.strip().startswith(("\u256d", "\u2570")):
            continue
        if not line:
            if raw.strip() and set(raw.strip()) <= set(_BOX + "-"):  # a ──── separator
                sections.append([])
            continue
        if line.startswith("For full helptext"):
            continue
        sections[-1].append(line)
    sections = [s for s in sections if s]
    if sections and "\u256d" not in text:  # drawn in ASCII: the title is a line of its own
        sections[0] = sections[0][1:]
        sections = [s for s in sections if s]
    if not sections:
        return "could not parse the options", ""
    problem = " ".join(sections[0])
    problem = problem[0].lower() + problem[1:]
    fix = ""
    for section in sections[1:]:
        options = [line for line in section[1:] if line.startswith("-")]
        if section[0].startswith("Perhaps you meant") and options:
            fix = "did you mean " + " or ".join(options[:3]) + "?"
        elif section[0].startswith("Argument helptext") and options:
            fix = "expected " + options[0]
    return problem, fix


_DATA_USAGE = """usage: mimetic data info FILE
       mimetic data check [--quick] FILE
       mimetic data import SOURCE OUT.hdf5 [--format FORMAT] [--overwrite]
       mimetic data export STORE OUT [--format FORMAT] [--overwrite]
  check reads every chunk of every dataset; --quick: metadata, lengths and float arrays only
  import: a dataset into a new store; export: a store as a standalone dataset
  FORMAT: robomimic (HDF5 file; the default), zarr (diffusion_policy replay buffer: a .zarr
  directory or .zarr.zip), minari (a Minari dataset directory, or for import its id under
  $MINARI_DATASETS_PATH; never downloaded), lerobot (a LeRobot v2.1 dataset directory).
  Without --format, import detects zarr, LeRobot and Minari directories by their layout."""


def _data(rest: list[str]) -> int:
    """``mimetic data info|check|import|export``."""
    fmt = None
    if "--format" in rest:  # the one option with a value
        at = rest.index("--format")
        fmt, rest = (rest[at + 1:at + 2] or [""])[0], rest[:at] + rest[at + 2:]
    for arg in [r for r in rest if r.startswith("--format=")]:
        fmt = arg.partition("=")[2]
        rest = [r for r in rest if r != arg]
    formats = ("robomimic", "zarr", "minari", "lerobot")
    flags = {r for r in rest if r.startswith("--")}
    rest = [r for r in rest if not r.startswith("--")]
    action = rest[0] if rest else ""
    allowed = {"info": set(), "check": {"--quick"}, "import": {"--overwrite"},
               "export": {"--overwrite"}}
    operands = 3 if action in ("import", "export") else 2
    if action not in allowed or len(rest) != operands or not flags <= allowed[action] or (
            fmt is not None and (action not in ("import", "export") or fmt not in formats)):
        print(_DATA_USAGE, file=sys.stderr)
        return 2
    import json

    from mimetic.data.store import DemonstrationStore, check_store

    path = rest[1]
    if action == "check":
        problems = check_store(path, quick="--quick" in flags, progress=True)
        for problem in problems:
            print(problem)
        print(f"{path}: {'OK' if not problems else f'{len(problems)} problem(s)'}")
        return 1 if problems else 0
    try:
        if action == "info":
            print(json.dumps(DemonstrationStore(path).info(), indent=2))
            return 0
        from mimetic.data import lerobot_format, minari_format, robomimic, zarr_replay

        if fmt is None and action == "import":
            fmt = ("zarr" if zarr_replay.is_replay_buffer(path)
                   else "lerobot" if lerobot_format.is_lerobot_dataset(path)
                   else "minari" if minari_format.is_minari_dataset(path) else None)
        fmt = fmt or "robomimic"
        overwrite = "--overwrite" in flags
        if action == "import":
            importer = {"robomimic": robomimic.import_robomimic, "zarr": zarr_replay.import_zarr,
                        "minari": minari_format.import_minari,
                        "lerobot": lerobot_format.import_lerobot}[fmt]
            store = importer(path, rest[2], overwrite=overwrite)
            print(f"{store.path}: {len(store)} episodes imported from {path} ({fmt})")
        else:
            exporter = {"robomimic": robomimic.export_robomimic, "zarr": zarr_replay.export_zarr,
                        "minari": minari_format.export_minari,
                        "lerobot": lerobot_format.export_lerobot}[fmt]
            exporter(path, rest[2], overwrite=overwrite)
            print(f"{rest[2]}: {fmt} {'file' if fmt == 'robomimic' else 'dataset'} written "
                  f"from {path}")
    except (ValueError, FileNotFoundError, FileExistsError, ModuleNotFoundError, NoSpaceError,
            LockTimeout) as error:
        print(f"mimetic data {action}: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
