"""The examples run as scripts (subprocess) and print what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from sim.dataset import load_demos

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "scripted_insertion.py"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(EXAMPLE), *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_scripted_insertion_succeeds_and_saves_what_it_recorded(tmp_path: Path) -> None:
    out = tmp_path / "demo.hdf5"
    proc = _run("--scene", "bimanual", "--seed", "2", "--duration", "4", "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "scene: bimanual (ur5, ur10), tolerance 6.0 mm, seed 2"
    for expected in ("picked up: True", "inserted: True", "released: True", "success: True"):
        assert any(line.startswith(expected) for line in lines), (expected, proc.stdout)
    rec = re.search(r"recorded: (\d+) samples over ([\d.]+) s at 100 Hz", proc.stdout)
    assert rec is not None, proc.stdout
    n_samples, duration = int(rec.group(1)), float(rec.group(2))
    assert duration == 4.0 and n_samples == 401  # 100 Hz of sim time, both ends included
    demo = load_demos(out)[0]
    assert demo.n_samples == n_samples and demo.attrs["success"] is True
    assert demo.attrs["operator"] == "example" and demo.obs["joint_pos"].shape == (401, 12)


def test_scripted_insertion_rejects_a_bad_tolerance() -> None:
    proc = _run("--tolerance", "50")
    assert proc.returncode == 2
    assert "expected tolerance_mm in [0.2, 10], got 50.0" in proc.stderr
    assert proc.stdout == ""
