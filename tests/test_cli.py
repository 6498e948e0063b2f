"""The command-line dispatcher."""

import argparse

import pytest

from server.cli import build_parser, main


def test_unknown_command_is_rejected(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def _leaf_parsers(parser: argparse.ArgumentParser, path: str = "bimanual"):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for sub in subs:
        for name, child in sub.choices.items():
            yield from _leaf_parsers(child, f"{path} {name}")


def test_every_cli_option_has_help_text() -> None:
    """Issue 11 bug 9: --scene, --kind, --observe, --n-basis, --seed, ... had no help."""
    missing = [
        f"{path} {action.option_strings[-1]}"
        for path, leaf in _leaf_parsers(build_parser())
        for action in leaf._actions
        if action.option_strings and action.help in (None, "") and action.dest != "help"
    ]
    assert missing == []


def test_observe_help_states_its_format() -> None:
    for args in (["model", "train"], ["eval"]):
        leaf = dict(_leaf_parsers(build_parser()))["bimanual " + " ".join(args)]
        (observe,) = [a for a in leaf._actions if "--observe" in a.option_strings]
        assert "comma" in observe.help and "joints" in observe.help


def test_generate_with_tolerance_zero_is_a_clean_argument_error(
    capsys: pytest.CaptureFixture[str], tmp_path
) -> None:
    """Issue 11 bug 9: --tolerance 0 started the progress bar, then raised SceneConfigError."""
    assert main(["demos", "generate", "--tolerance", "0", "--n", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--tolerance" in err and "[0.2, 10]" in err
    assert "Traceback" not in err and "demos:" not in err  # no progress bar started
    assert not (tmp_path / "demos.hdf5").exists()
