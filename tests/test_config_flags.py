"""CLI flags derived from the config dataclasses (``sim.config_flags``): one flag per exposed
field with the field's docstring as help, the dataclass back from the parsed flags, and a bad value
reported once, in the dataclass's words."""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import pytest

from learning import cli as learning_cli
from learning.episode import EpisodeSettings
from learning.evaluate import EvalConfig
from learning.reproduce import ReproduceConfig
from server import serve_cli
from server.cli import build_parser, main
from server.errors import SettingsError
from server.settings import ServerSettings
from server.study import cli as study_cli
from server.study.errors import StudyInputError
from server.study.synth import SynthConfig
from sim import backends
from sim import cli as sim_cli
from sim.config_flags import ConfigFlags, field_docs, first_sentence, flag_name
from sim.errors import SimError
from sim.generate import GenerateConfig
from tests.test_cli import _leaf_parsers

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True, kw_only=True)
class Toy:
    """A config of every supported field kind."""

    count: int = 3
    """How many. Second sentence, not in the help."""
    gap_mm: float = 1.5
    """Gap [mm]; 100% of it."""
    label: str | None = None
    """A name."""
    mode: Literal["fast", "slow"] = "fast"
    """Speed."""
    kinds: tuple[Literal["a", "b", "c"], ...] = ("a",)
    """Kinds, in order."""
    bounds: tuple[float, float] | None = (0.0, 1.0)
    """Lower and upper bound."""
    folder: Path = Path("out")
    """Where to write."""
    loud: bool = False
    """Print more."""
    colour: bool = True
    """Colour the output."""
    auto: bool | None = None
    """Decide by itself."""
    undocumented: int = 0

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"expected count >= 1 and gap_mm > 0, got {self.count}")


TOY_FIELDS = ("count", "gap_mm", "label", "mode", "kinds", "bounds", "folder", "loud", "colour",
              "auto")  # fmt: skip


def _toy_parser(**kw: Any) -> tuple[argparse.ArgumentParser, ConfigFlags[Toy]]:
    flags = ConfigFlags(Toy, TOY_FIELDS, **kw)
    parser = argparse.ArgumentParser(exit_on_error=False)
    flags.add_to(parser)
    return parser, flags


def test_field_docs_are_the_strings_under_the_fields() -> None:
    docs = field_docs(Toy)
    assert docs["count"] == "How many. Second sentence, not in the help."
    assert docs["gap_mm"] == "Gap [mm]; 100% of it."
    assert "undocumented" not in docs
    assert field_docs(EvalConfig)["trials"] == "Trials per model (paper: 30)."
    assert first_sentence(docs["count"]) == "How many."


def test_flag_names_drop_unit_suffixes_but_keep_hz() -> None:
    assert flag_name("tolerance_mm") == ("--tolerance", "MM")
    assert flag_name("push_var_n2") == ("--push-var", "N2")
    assert flag_name("timeout_s") == ("--timeout", "S")
    assert flag_name("policy_hz") == ("--policy-hz", None)
    assert flag_name("n") == ("--n", None)


def test_defaults_round_trip_to_the_dataclass_defaults() -> None:
    parser, flags = _toy_parser()
    assert flags.build(parser.parse_args([])) == Toy()


def test_every_kind_of_field_parses() -> None:
    parser, flags = _toy_parser(rename={"folder": "--dir"})
    argv = ["--count", "7", "--gap", "0.5", "--label", "x", "--mode", "slow", "--kinds", "c,a",
            "--bounds=-1,2.5", "--dir", "/tmp/t", "--loud", "--no-colour", "--no-auto"]  # fmt: skip
    toy = flags.build(parser.parse_args(argv))
    assert toy == Toy(count=7, gap_mm=0.5, label="x", mode="slow", kinds=("c", "a"),
                      bounds=(-1.0, 2.5), folder=Path("/tmp/t"), loud=True, colour=False,
                      auto=False)  # fmt: skip
    for bad in (["--mode", "medium"], ["--kinds", "a,d"], ["--bounds", "1,2,3"], ["--count", "x"]):
        with pytest.raises(argparse.ArgumentError):
            parser.parse_args(bad)


def test_help_is_the_first_sentence_of_the_docstring_plus_the_default() -> None:
    parser, _ = _toy_parser()
    text = " ".join(parser.format_help().split())
    assert "--count COUNT How many. (default: 3)" in text
    assert "--gap MM Gap [mm]; 100% of it. (default: 1.5)" in text  # % escaped for argparse
    assert "comma-separated, a subset of a,b,c" in text and "Second sentence" not in text
    assert "--no-colour Disable (default on): Colour the output." in text


def test_an_optional_set_holds_only_the_flags_given() -> None:
    parser, flags = _toy_parser(optional=True)
    assert flags.values(parser.parse_args([])) == {}
    assert flags.values(parser.parse_args(["--gap", "2", "--no-auto"])) == {
        "gap_mm": 2.0, "auto": False,
    }  # fmt: skip


def test_a_bad_value_raises_the_dataclass_error_with_flags_named() -> None:
    parser, flags = _toy_parser()
    with pytest.raises(ValueError) as info:
        flags.build(parser.parse_args(["--count", "0"]))
    assert flags.explain(str(info.value)) == "expected --count >= 1 and --gap > 0, got 0"


def test_fields_without_docstring_or_unknown_are_refused() -> None:
    with pytest.raises(TypeError, match="docstring"):
        ConfigFlags(Toy, ("undocumented",))
    with pytest.raises(TypeError, match="nope"):
        ConfigFlags(Toy, ("count",), rename={"nope": "--x"})


# --- the bimanual CLI ---------------------------------------------------------------------
def _flag_sets() -> list[tuple[str, ConfigFlags[object]]]:
    config, episode, policy = learning_cli._eval_flags()
    return [
        ("bimanual eval", config), ("bimanual eval", episode), ("bimanual eval", policy),
        ("bimanual reproduce", learning_cli._reproduce_flags()),
        ("bimanual reproduce", backends._flags()),
        ("bimanual demos generate", sim_cli._GENERATE_FLAGS),
        ("bimanual demos generate", backends._flags()),
        ("bimanual serve", serve_cli._serve_flags()),
        ("bimanual study synth", study_cli._synth_flags()),
    ]  # fmt: skip


def test_every_exposed_field_has_its_flag_with_the_docstring_as_help() -> None:
    leaves = dict(_leaf_parsers(build_parser()))
    n = 0
    for path, flags in _flag_sets():
        options = {o: a for a in leaves[path]._actions for o in a.option_strings}
        docs = field_docs(flags.cls)
        for name, flag in flags.flags.items():
            action = options[flag.flag]
            assert action.help is not None
            assert (
                action.help.replace("%%", "%")
                .removeprefix("Disable (default on): ")
                .startswith(first_sentence(docs[name]))
            ), (path, name)
            n += 1
    assert n >= 48  # eval 18 + 2 + 6, reproduce 8 + 2, generate 14 + 2, serve 9, synth 3


def _documented_commands() -> list[tuple[str, str]]:
    """(file, command line) of every ``bimanual ...`` command in README.md and docs/."""
    found = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        lines = path.read_text().splitlines()
        for i, line in enumerate(lines):
            if not re.match(r"\s*(\$ )?bimanual [a-z]", line):
                continue
            command = line
            while command.rstrip().endswith("\\") and i + 1 < len(lines):
                i += 1
                command = command.rstrip()[:-1] + " " + lines[i]
            found.append((path.name, command.split("  #")[0].strip().removeprefix("$ ")))
    return found


def test_every_flag_in_the_docs_is_an_option_of_its_command() -> None:
    leaves = dict(_leaf_parsers(build_parser()))
    commands = _documented_commands()
    assert len(commands) > 20
    unknown = []
    for where, command in commands:
        words = command.split()
        path = "bimanual"
        for w in words[1:]:
            deeper = f"{path} {w}"
            if deeper not in leaves and not any(k.startswith(deeper + " ") for k in leaves):
                break
            path = f"{path} {w}"
        if path not in leaves:
            continue  # prose that starts with the word, not a command
        options = {o for a in leaves[path]._actions for o in a.option_strings}
        unknown += [(where, path, f) for f in re.findall(r"--[a-z][a-z-]*", command)
                    if f not in options]  # fmt: skip
    assert unknown == []


@pytest.mark.parametrize(
    ("argv", "make", "flags"),
    [
        (["demos", "generate", "--tolerance", "0"], lambda: GenerateConfig(tolerance_mm=0.0),
         lambda: sim_cli._GENERATE_FLAGS),
        (["demos", "generate", "--approach-end", "0.5"], lambda: GenerateConfig(approach_end=0.5),
         lambda: sim_cli._GENERATE_FLAGS),
        (["eval", "--trials", "0"], lambda: EvalConfig(trials=0),
         lambda: learning_cli._eval_flags()[0]),
        (["eval", "--push-var", "-1"], lambda: EvalConfig(push_var_n2=-1.0),
         lambda: learning_cli._eval_flags()[0]),
        (["eval", "--timeout", "-2"], lambda: EpisodeSettings(timeout_s=-2.0),
         lambda: learning_cli._eval_flags()[1]),
        (["reproduce", "--tables", "3"], lambda: ReproduceConfig(tables=(3,)),
         lambda: learning_cli._reproduce_flags()),
    ],
)  # fmt: skip
def test_a_bad_value_is_the_dataclass_error_once(
    argv: list[str], make, flags, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pytest.raises((SimError, ValueError)) as info:
        make()
    expected = flags().explain(str(info.value))
    assert expected != str(info.value) or "--" in expected  # the flag is named, not the field
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {expected}\n"
    assert not (tmp_path / "out").exists()  # nothing started


def test_a_bad_serve_value_is_the_settings_error_once(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SettingsError) as info:
        ServerSettings(max_recording_s=0.5)
    assert main(["serve", "--max-recording", "0.5"]) == 2
    out = capsys.readouterr().out
    expected = str(info.value).replace("max_recording_s", "--max-recording")
    assert out == f"bimanual serve: {expected}\n"
    assert out.count("[1, 3600]") == 1


def test_a_bad_synth_value_is_the_config_error_once(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pytest.raises(StudyInputError) as info:
        SynthConfig(trials_per_condition=0)
    assert main(["study", "synth", "--trials", "0", "--data", str(tmp_path / "d")]) == 2
    expected = study_cli._synth_flags().explain(str(info.value))
    assert "--participants and --trials >= 1" in expected
    assert capsys.readouterr().err == f"bimanual study: error: {expected}\n"
    assert not (tmp_path / "d").exists()


def test_eval_policy_overrides_are_the_flags_given() -> None:
    args = build_parser().parse_args(
        ["eval", "--lookahead", "0.1", "--velocity-reversion", "0", "--out", "x"]
    )
    _, _, policy = learning_cli._eval_flags()
    assert policy.values(args) == {"lookahead": 0.1, "velocity_reversion_s": 0.0}


def test_velocity_reversion_takes_demos_or_seconds(capsys: pytest.CaptureFixture[str]) -> None:
    _, _, policy = learning_cli._eval_flags()
    for given, value in (("demos", "demos"), ("2.5", 2.5), ("0", 0.0)):
        args = build_parser().parse_args(["eval", "--velocity-reversion", given, "--out", "x"])
        assert policy.values(args) == {"velocity_reversion_s": value}
    with pytest.raises(SystemExit):
        build_parser().parse_args(["eval", "--velocity-reversion", "demo", "--out", "x"])
    assert (
        "argument --velocity-reversion: expected a float or one of demos, got 'demo'"
        in capsys.readouterr().err
    )
