"""Push-timing sweep (``bimanual eval --push-sweep``): one evaluation per push window.

The paper pushes once, 4.5–7.5 s into the run. A phase estimator that only holds for that window
is tuned to it; the sweep moves a window of the same length across the whole task and evaluates
every model at each start, so a result says where in the task a push is survived.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from learning.errors import ConfigError
from learning.evaluate import EvalConfig, evaluate


def parse_starts(text: str) -> tuple[float, ...]:
    """Window starts [s] from ``"0,1.5,3"`` or a range ``"START:STOP:STEP"`` (STOP included)."""
    try:
        if ":" in text:
            a, b, step = (float(v) for v in text.split(":"))
            if not step > 0 or b < a:
                raise ValueError
            n = round((b - a) / step) + 1
            starts = tuple(round(a + i * step, 6) for i in range(n))
        else:
            starts = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(
            f"push sweep: expected START:STOP:STEP or comma-separated starts [s], got {text!r}"
        ) from None
    if not starts or min(starts) < 0:
        raise ConfigError(f"push sweep: expected starts >= 0 s, got {text!r}")
    return starts


def push_sweep(
    config: EvalConfig, starts: Sequence[float], out: str | Path, *, progress: bool = False
) -> dict[str, Any]:
    """Evaluate ``config`` with its push window moved to each start (same length [s]).

    Writes ``out/push_<start>s/`` per window (as ``bimanual eval``), ``out/sweep.json`` and
    ``out/sweep.md``; returns {"length_s", "windows": [{"start_s", "end_s", "summary"}]}.
    """
    out = Path(out)
    length = config.push_end_s - config.push_start_s
    windows = []
    for s in starts:
        cfg = replace(config, disturbance="push", push_start_s=float(s), push_end_s=s + length)
        res = evaluate(cfg, out / f"push_{s:g}s", progress=progress)
        windows.append({"start_s": float(s), "end_s": s + length, "summary": res["summary"]})
    result = {"config": {**res["config"], "push_start_s": None, "push_end_s": None},
              "length_s": length, "windows": windows}  # fmt: skip
    (out / "sweep.json").write_text(json.dumps(result, indent=1))
    table = format_sweep(result, config.models)
    (out / "sweep.md").write_text(table + "\n")
    print(table)
    return result


def format_sweep(result: dict[str, Any], models: Sequence[str]) -> str:
    """Markdown table: one row per window, success rate [%] (n) per model."""
    lines = [
        "| push window [s] | " + " | ".join(models) + " |",
        "| --- | " + " | ".join("---" for _ in models) + " |",
    ]
    for w in result["windows"]:
        sm = w["summary"]
        cells = [f"{sm[m]['success_rate']:.1f} % ({sm[m]['n']})" for m in models]
        lines.append(f"| {w['start_s']:g}–{w['end_s']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
