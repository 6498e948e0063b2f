"""The examples run as scripts (subprocess) and print what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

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
    assert "expected tolerance_mm in [0.2, 10] mm, got 50.0" in proc.stderr
    assert proc.stdout == ""


def test_demos_taught_through_the_app_with_a_pause_above_the_pegs_train_a_policy_that_inserts(
    tmp_path: Path,
) -> None:
    """Two space-mouse demos over /ws/control that stop aligned above the pegs for 1.5 s before
    descending (the dwell that stalled session-2 policies), EnBIP on joints, one run."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "teach_in_app.py"), "--data", str(tmp_path),
         "--space-mouse", "2", "--kinesthetic", "0", "--pause", "1.5", "--push-n", "0"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count("inserted=True") == 2, proc.stdout
    assert "outcome: success success=True" in proc.stdout, proc.stdout
    demos = [d for f in sorted((tmp_path / "demos").glob("*.hdf5")) for d in load_demos(f)]
    assert len(demos) == 2
    for d in demos:  # the pause is in the file: the bracket still for >= 1 s while aligned
        v = np.linalg.norm(np.diff(d.obs["bracket_pose"][:, :3], axis=0), axis=1) * 50.0
        still = np.convolve(v < 2e-3, np.ones(50), "valid") == 50  # 1 s at 50 Hz
        assert still.any()
