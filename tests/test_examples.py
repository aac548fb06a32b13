"""The examples run as a user runs them (a fresh process each) and do what they say."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(script: str, *args: str) -> dict[str, str]:
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0, f"{script} failed:\n{out.stderr[-2000:]}"
    return dict(line.split(": ", 1) for line in out.stdout.strip().splitlines() if ": " in line)


def test_frame_by_frame_loop_climbs_after_the_lever_pulse_on_one_core():
    """Trimmed hover, then 4 s of frames with a +0.05 thrust-lever pulse from 1 to 3 s: the
    aircraft climbs, stays near zero airspeed, and the runtime ran on one core (Linux)."""
    r = _run("step_frame_by_frame.py", "--frames", "200")
    assert r["frames"] == "200" and r["diverged"] == "False"
    assert float(r["altitude_end_ft"]) > float(r["altitude_start_ft"]) + 1.0
    assert abs(float(r["cas_end_kt"])) < 5.0
    if hasattr(os, "sched_setaffinity") and os.environ.get("XV15_ONE_CORE", "1") != "0":
        assert r["runtime"].startswith("one core")
    assert float(r["us_per_frame"]) > 0.0
