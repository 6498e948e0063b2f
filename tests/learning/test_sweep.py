"""Push-timing sweep: window parsing and the table."""

from __future__ import annotations

import pytest

from learning.errors import ConfigError
from learning.evaluate import EvalConfig
from learning.sweep import format_sweep, parse_starts


def test_parse_starts_reads_ranges_with_the_stop_included_and_lists() -> None:
    assert parse_starts("0:3:1") == (0.0, 1.0, 2.0, 3.0)
    assert parse_starts("0.5:1.5:0.5") == (0.5, 1.0, 1.5)
    assert parse_starts("4.5, 6") == (4.5, 6.0)


@pytest.mark.parametrize("text", ["", "a,b", "3:1:1", "0:3:0", "-1,2", "1:2"])
def test_parse_starts_rejects_what_is_not_a_window_list(text: str) -> None:
    with pytest.raises(ConfigError, match="push sweep: expected"):
        parse_starts(text)


def test_eval_config_rejects_an_empty_push_window_and_an_unknown_direction() -> None:
    with pytest.raises(ConfigError, match=r"push window: expected 0 <= start < end \[s\], got 5"):
        EvalConfig(push_start_s=5.0, push_end_s=5.0)
    with pytest.raises(ConfigError, match="push_direction: expected 'backwards' or 'sideways'"):
        EvalConfig(push_direction="up")  # type: ignore[arg-type]


def test_format_sweep_has_one_row_per_window_and_a_column_per_model() -> None:
    s = {"n": 3, "success_rate": 66.666}
    both = {"enbip": s, "promp": s}
    res = {"windows": [{"start_s": 0.0, "end_s": 3.0, "summary": both},
                       {"start_s": 1.0, "end_s": 4.0, "summary": both}]}  # fmt: skip
    lines = format_sweep(res, ["enbip", "promp"]).splitlines()
    assert lines[0] == "| push window [s] | enbip | promp |"
    assert lines[2] == "| 0–3 | 66.7 % (3) | 66.7 % (3) |" and len(lines) == 4


def test_feedforward_follows_how_the_training_demos_were_made() -> None:
    from types import SimpleNamespace

    from learning.episode import demos_teleoperated

    def demos(*modes: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(attrs={"mode": m}) for m in modes]

    assert demos_teleoperated(demos("space_mouse", "kinesthetic", "scripted"))
    assert not demos_teleoperated(demos("scripted", "scripted", "space_mouse"))
    assert not demos_teleoperated([SimpleNamespace(attrs={}), SimpleNamespace(attrs={})])
