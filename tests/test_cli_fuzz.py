"""Fuzzing the command line: every option of every registered command, given random values of
its declared type (and of the wrong type, length or range), is either accepted (exit 0) or
refused with a short message (exit 2) by parsing and config validation alone -- never a
traceback, never a run directory. The options are walked from the config dataclasses when the
test runs, so a field added to a config is fuzzed without touching this file."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
import re
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from mimetic.cli import TABLES, main, parse_command
from mimetic.core.configs import cli_flags, nan_fields
from mimetic.reporting.runs import created_count

ENTRIES = [(command, name) for command, (_, table) in TABLES.items() for name in table]

EXAMPLES = int(os.environ.get("MIMETIC_FUZZ_EXAMPLES", "1"))
"""Examples per command (``MIMETIC_FUZZ_EXAMPLES=20 pytest tests/test_cli_fuzz.py`` digs
deeper). One example gives every option of a command a value, one parse each: about 1,100
parses over all commands at 20-60 ms apiece, so CI runs one, the simplest draw, which the
strategies make every option's most hostile edge; random values come from more examples and
from :func:`test_random_combinations_parse_or_exit_2_without_a_traceback`."""


def _fuzz(examples: int) -> settings:
    """Reproducible (derandomized, no example database) and unshrunk: a failing example of
    a hundred parses takes minutes to shrink, and the draws it prints, labelled by flag,
    already show the culprit."""
    return settings(derandomize=True, database=None, deadline=None, max_examples=examples,
                    phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow, HealthCheck.data_too_large])


HUGE = 10**30
WRONG_WORDS = ("", "nan", "inf", "-1", "1.5", "1e400", "abc", "None", "True", "0x10", "-")


# -------------------------------------------------------------------- options of a command
@dataclasses.dataclass(frozen=True)
class Option:
    """One leaf field of a command's config as the command line shows it."""

    dotted: str
    """``learner.trainer.optim.learning_rate``."""
    flag: str
    """``--learner.trainer.optim.learning-rate``."""
    annotation: Any
    """The field's type, ``Annotated`` markers removed."""

    @property
    def negated(self) -> str:
        """A bool option's ``--no-`` form (``--trainer.progress`` -> ``--trainer.no-progress``)."""
        head, dot, last = self.flag[2:].rpartition(".")
        return f"--{head}{dot}no-{last}"


def _strip(annotation: Any) -> Any:
    while get_origin(annotation) is typing.Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _leaf_annotations(kind: type, prefix: str = "") -> Iterator[tuple[str, Any]]:
    hints = typing.get_type_hints(kind, include_extras=True)
    for field in dataclasses.fields(kind):
        annotation = _strip(hints[field.name])
        if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
            yield from _leaf_annotations(annotation, f"{prefix}{field.name}.")
        else:
            yield prefix + field.name, annotation


def options_of(kind: type) -> list[Option]:
    """Every option of config class ``kind``, nested configs included (suppressed fields have
    no flag and are left out)."""
    flags = cli_flags(kind)
    return [Option(dotted, flags[dotted], annotation)
            for dotted, annotation in _leaf_annotations(kind) if dotted in flags]


def _help_flags(command: str, name: str) -> set[str]:
    """The flags ``mimetic COMMAND NAME --help`` lists (what tyro really generates)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exit_info:
        parse_command(command, name, ["--help"])
    assert exit_info.value.code == 0
    return set(re.findall(r"(?<![\w-])--[A-Za-z][\w.-]*", out.getvalue()))


# ---------------------------------------------------------------- values from a type
def _is_union(annotation: Any) -> bool:
    origin = get_origin(annotation)
    return origin is typing.Union or str(origin) == "<class 'types.UnionType'>"


def _words(annotation: Any) -> st.SearchStrategy[list[str]]:
    """Command-line words for one value of ``annotation``: mostly of that type (edge values
    included), sometimes not (a wrong word, a tuple of the wrong length). Hypothesis tries
    the simplest draw first, so each strategy's first branch is its most hostile edge
    (10**30, nan, a name longer than a file name may be, a misspelt choice, an empty tuple)."""
    annotation = _strip(annotation)
    origin, args = get_origin(annotation), get_args(annotation)
    wrong = st.sampled_from(WRONG_WORDS).map(lambda word: [word])
    if annotation is int:
        edges = st.sampled_from([HUGE, -HUGE, 2**63, -1, 0, 2**31])
        return st.one_of(edges, st.integers()).map(lambda v: [str(v)]) | wrong
    if annotation is float:
        edges = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e308, -1e308, 5e-324,
                                 0.0, -0.0, float(HUGE)])
        return st.one_of(edges, st.floats()).map(lambda v: [repr(v)]) | wrong
    if annotation is str:
        long = st.integers(256, 4096).map(lambda n: "x" * n)  # longer than a file name may be
        text = st.text(st.characters(exclude_categories=("Cc", "Cs")), max_size=12)
        return (long | text.filter(lambda s: s not in ("-h", "--help"))).map(lambda s: [s]) | wrong
    if origin is Literal:
        choices = [str(choice) for choice in args]
        mangled = st.sampled_from(choices).map(lambda c: [c.upper() + "x"])
        return mangled | st.sampled_from(choices).map(lambda c: [c]) | wrong
    if _is_union(annotation):
        members = [m for m in args if m is not type(None)]
        none = [st.just(["None"])] if len(members) < len(args) else []
        return st.one_of(*(_words(m) for m in members), *none)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return st.lists(_words(args[0]), max_size=4).map(_flat)
        other = st.lists(_words(args[0]), max_size=len(args) + 2).map(_flat)
        return other | st.tuples(*(_words(a) for a in args)).map(_flat)
    raise AssertionError(f"no strategy for {annotation!r}: teach _words this type")


def _flat(groups: Any) -> list[str]:
    return [word for group in groups for word in group]


def arguments(option: Option) -> st.SearchStrategy[list[str]]:
    """The words that give ``option`` a value: the flag and its value(s); a bool option's
    ``--name`` / ``--no-name`` (and, wrongly, a value after it)."""
    if _strip(option.annotation) is bool:
        return st.sampled_from([[option.flag, "maybe"], [option.flag], [option.negated],
                                [option.negated, "True"]])
    return _words(option.annotation).map(lambda words: [option.flag, *words])


def command_lines(options: list[Option]) -> st.SearchStrategy[list[str]]:
    """Several options of one command at once, each with a value (cross-field checks)."""
    chosen = st.lists(st.sampled_from(options), min_size=2, max_size=4,
                      unique_by=lambda option: option.dotted)
    return chosen.flatmap(lambda some: st.tuples(*(arguments(o) for o in some)).map(_flat))


# ---------------------------------------------------------------------------- the checks
def parsed(command: str, name: str, args: list[str]) -> tuple[object | None, int, str]:
    """``parse_command``'s config and exit status, and what it wrote to stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        config, code = parse_command(command, name, args)
    return config, code, err.getvalue()


def check_outcome(command: str, name: str, args: list[str], runs: Path) -> None:
    """Exit 0 with a config of the entry's type, or exit 2 with a message of at most three
    lines naming the command; no traceback either way, and no run directory."""
    before = created_count()
    config, code, err = parsed(command, name, args)
    assert "Traceback" not in err, (args, err)
    if code == 0:
        default = TABLES[command][1][name].load_config()
        assert isinstance(config, type(default)), (args, config)
        assert not nan_fields(config), (args, nan_fields(config))
    else:
        assert (config, code) == (None, 2), (args, code)
        lines = err.strip().splitlines()
        assert lines and len(lines) <= 3, (args, err)
        assert lines[0].startswith(f"mimetic {command} {name}: "), (args, err)
    assert created_count() == before and _nothing_written(runs), (args, err)


def _nothing_written(runs: Path) -> bool:
    """``runs`` is empty and nothing sits beside it (the working directory)."""
    return not any(runs.iterdir()) and [p.name for p in runs.parent.iterdir()] == ["runs"]


@pytest.fixture
def runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty ``MIMETIC_RUNS``; the working directory is ``tmp_path`` too, so a run
    directory made under a relative ``--out-root`` would also show."""
    folder = tmp_path / "runs"
    folder.mkdir()
    monkeypatch.setenv("MIMETIC_RUNS", str(folder))
    monkeypatch.delenv("MIMETIC_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)
    return folder


# ------------------------------------------------------------------------------ the tests
@pytest.mark.parametrize(("command", "name"), ENTRIES, ids=[f"{c}-{n}" for c, n in ENTRIES])
def test_the_walked_options_are_the_flags_the_command_shows(command: str, name: str) -> None:
    kind = type(TABLES[command][1][name].load_config())
    shown = _help_flags(command, name)
    options = options_of(kind)
    assert options, name
    for option in options:
        assert option.flag in shown, (option, sorted(shown))
        if _strip(option.annotation) is bool:
            assert option.negated in shown, (option, sorted(shown))


@pytest.mark.parametrize(("command", "name"), ENTRIES, ids=[f"{c}-{n}" for c, n in ENTRIES])
@_fuzz(EXAMPLES)
@given(data=st.data())
def test_every_option_parses_or_exits_2_without_a_traceback(
        command: str, name: str, runs: Path, data: st.DataObject) -> None:
    kind = type(TABLES[command][1][name].load_config())
    for option in options_of(kind):
        check_outcome(command, name, data.draw(arguments(option), label=option.flag), runs)


@pytest.mark.parametrize(("command", "name"), ENTRIES, ids=[f"{c}-{n}" for c, n in ENTRIES])
@_fuzz(8 * EXAMPLES)
@given(data=st.data())
def test_random_combinations_parse_or_exit_2_without_a_traceback(
        command: str, name: str, runs: Path, data: st.DataObject) -> None:
    options = options_of(type(TABLES[command][1][name].load_config()))
    check_outcome(command, name, data.draw(command_lines(options), label="args"), runs)


@pytest.mark.parametrize(("command", "name"), ENTRIES, ids=[f"{c}-{n}" for c, n in ENTRIES])
def test_the_defaults_parse(command: str, name: str, runs: Path) -> None:
    config, code, err = parsed(command, name, [])
    assert code == 0 and config == TABLES[command][1][name].load_config(), err


INVALID = [
    ["train", "maxent-irl", "--size", "-1"],
    ["train", "maxent-irl", "--size", "nan"],
    ["train", "bc", "--trainer.optim.learning-rate", "nan"],
    ["train", "bc", "--trainer.optim.betas", "0.9"],
    ["run", "compounding-errors", "--horizons", "1"],
    ["run", "compounding-errors", "--env", "mars"],
    ["run", "irl-gridworld", "--resume", "no-such-run"],
    ["run", "irl-gridworld", "--resume", "x" * 300],
    ["bench", "irl", "--no-such-option", "1"],
]


@pytest.mark.parametrize("argv", INVALID, ids=[f"{a[1]} {a[2]} {a[3][:12]}" for a in INVALID])
def test_main_exits_2_with_two_lines_and_no_run_directory(
        argv: list[str], runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"mimetic {argv[0]} {argv[1]}: "), lines
    assert "Traceback" not in captured.err
    assert _nothing_written(runs)


def test_a_validation_error_names_the_flag(runs: Path) -> None:
    _, code, err = parsed("train", "bc", ["--trainer.optim.learning-rate", "-1"])
    assert code == 2 and err.startswith("mimetic train bc: --trainer.optim.learning-rate: "), err
    _, code, err = parsed("train", "maxent-irl", ["--size", "0"])  # a flattened (--size) field
    assert code == 2 and err.startswith("mimetic train maxent-irl: --size: "), err
