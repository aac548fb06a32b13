"""Bad input and faults at the ``xv15`` command line: each ends in one clear line and a non-zero
exit status before any work, results are strict JSON, files are whole or absent.

Run in-process (``cli.main``); the trimmer, the flight and the solver are replaced by stand-ins
that fail the test when a refused command reaches them, so these cases take a second each. One
case trims for real: a condition inside the domain that does not converge, under ``--json``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest

import control_design.trim as trim_mod
from xv15gym import cli, demo
from xv15gym import io as xio

# Well under the 5-40 s a trim takes (the check comes before any solve or compile), with room
# for a loaded machine; the stand-ins for the work are the strict check.
FAST_S = 8.0


def strict_json(text: str):
    """json.loads that refuses NaN and Infinity (Python's json.loads accepts them)."""

    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Building a trimmer, flying the demo or compiling a flight fails the test."""

    def refuse(*a, **k):
        raise AssertionError("a refused command started its work")

    monkeypatch.setattr(trim_mod, "Trimmer", refuse)
    monkeypatch.setattr(demo, "run_flight", refuse)
    monkeypatch.setattr("xv15gym.simulate.fly", refuse)


def run(argv, capsys) -> tuple[int, str, str, float]:
    """``xv15 argv`` in-process: (exit status, stdout, stderr, seconds); argparse's exit too."""
    t0 = time.perf_counter()
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    wall = time.perf_counter() - t0
    out, err = capsys.readouterr()
    return rc, out, err, wall


# ----------------------------------------------------------------------------------------------
# Conditions outside the model's domain
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "option", "value", "range_"),
    [
        (["--flap-deg", "200"], "--flap-deg", "200", "0 to 75 deg"),
        (["--flap-deg", "100"], "--flap-deg", "100", "0 to 75 deg"),
        (["--flap-deg=-20"], "--flap-deg", "-20", "0 to 75 deg"),
        (["--airspeed-kt=-10"], "--airspeed-kt", "-10", "0 to 300 kt"),
        (["--airspeed-kt", "0,1000"], "--airspeed-kt", "1,000", "0 to 300 kt"),
        (["--nacelle-deg=-10"], "--nacelle-deg", "-10", "0 to 95 deg"),
        (["--nacelle-deg", "120"], "--nacelle-deg", "120", "0 to 95 deg"),
        (["--weight-lb", "0"], "--weight-lb", "0", "10,083 to 15,000 lb"),
        (["--weight-lb=-1"], "--weight-lb", "-1", "10,083 to 15,000 lb"),
        (["--weight-lb", "1e9"], "--weight-lb", "1e+09", "10,083 to 15,000 lb"),
        (["--altitude-ft", "100000"], "--altitude-ft", "100,000", " ft ("),
        (["--gamma-deg", "80"], "--gamma-deg", "80", "-30 to 30 deg"),
    ],
)
@pytest.mark.parametrize("command", ["trim", "linearize"])
def test_a_condition_outside_the_domain_is_refused_in_one_line_before_any_solve(
    no_work, capsys, command, argv, option, value, range_
):
    rc, out, err, wall = run([command, *argv, "--json"], capsys)
    assert rc == 2 and out == ""
    line = one_line(err)
    assert line.startswith(f"xv15 {command}: {option} {value} is outside the model's"), line
    assert range_ in line and line.endswith(")")  # the range with its basis
    assert wall < FAST_S


@pytest.mark.parametrize("command", ["trim", "linearize"])
def test_a_climb_angle_in_hover_is_refused_not_ignored(no_work, capsys, command):
    rc, out, err, wall = run([command, "--airspeed-kt", "0,40", "--gamma-deg", "10"], capsys)
    assert rc == 2 and out == ""
    line = one_line(err)
    assert "--gamma-deg 10 deg needs airspeed: at --airspeed-kt 0" in line, line
    assert wall < FAST_S


def test_sim_refuses_an_altitude_outside_the_domain_before_the_trim(no_work, capsys, tmp_path):
    rc, _, err, wall = run(["sim", "--altitude-ft", "100000", "--out", str(tmp_path)], capsys)
    assert rc == 2 and "--altitude-ft 100,000 is outside the model's" in one_line(err)
    assert wall < FAST_S


# ----------------------------------------------------------------------------------------------
# Arguments bounded before any work
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["sim", "--duration=-5"], "--duration: -5 s must be above 0 and at most 3,600 s"),
        (["sim", "--duration", "0"], "--duration: 0 s must be above 0"),
        (["sim", "--duration", "1e9"], "--duration: 1e+09 s must be above 0 and at most 3,600"),
        (["sim", "--seed", str(2**64)], "--seed: 18,446,744,073,709,551,616 is outside 0 to"),
        (["sim", "--seed=-1"], "--seed: -1 is outside 0 to 4,294,967,295"),
        (["sim", "--collective-step", "5"], "--collective-step: 5 is outside -1 to 1"),
        (["sim", "--step-time=-1"], "--step-time: -1 s is outside 0 to"),
        (["train", "--timesteps", "0"], "--timesteps: 0 is outside 1 to 2,147,483,647"),
        (["train", "--timesteps", "1e12"], "--timesteps: 1,000,000,000,000 is outside"),
        (["train", "--seed=-2"], "--seed: -2 is outside 0 to"),
        (["train", "--num-envs", "0"], "--num-envs: 0 is outside 1 to 65,536"),
        (["evaluate", "--episodes", "0"], "--episodes: 0 is outside 1 to 10,000"),
        (["evaluate", "--episodes", "1e9"], "--episodes: 1,000,000,000 is outside"),
        (["evaluate", "--seed", "1.5"], "--seed: not a whole number"),
    ],
)
def test_bad_arguments_end_in_one_line_before_any_work(no_work, capsys, argv, says):
    rc, out, err, wall = run(argv, capsys)
    assert rc == 2 and out == ""
    line = one_line(err)
    assert line.startswith(f"xv15 {argv[0]}: error: argument ") and says in line, line
    assert wall < FAST_S


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--duration", "0.001"], "--duration 0.001 s is shorter than one frame (0.02 s)"),
        (
            ["--duration", "10", "--step-time", "20"],
            "--step-time 20 s is after the end of the flight (--duration 10 s)",
        ),
    ],
)
def test_sim_bounds_between_options_are_checked_before_the_trim(
    no_work, capsys, tmp_path, argv, says
):
    rc, _, err, wall = run(["sim", *argv, "--out", str(tmp_path)], capsys)
    assert rc == 2 and one_line(err) == f"xv15 sim: {says}"
    assert wall < FAST_S


def test_sim_refuses_a_lever_step_beyond_its_travel_once_the_trim_is_known(
    monkeypatch, capsys, tmp_path
):
    """--collective-step 0.6 is within -1..1 but takes a trimmed lever of 0.7 to 1.3: refused
    after the trim (the lever is known then), before the flight is compiled."""
    trimmed = SimpleNamespace(converged=True)
    fake = SimpleNamespace(params=None, trim=lambda cond: trimmed)
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: fake)
    monkeypatch.setattr(trim_mod, "summary", lambda params, r: {})
    lever = SimpleNamespace(collective=np.float32(0.7))
    monkeypatch.setattr(trim_mod, "sim_state", lambda r, dtype, params: (None, lever))

    def no_flight(*a, **k):
        raise AssertionError("the flight was compiled")

    monkeypatch.setattr("xv15gym.simulate.fly", no_flight)
    rc, out, err, _ = run(["sim", "--collective-step", "0.6", "--out", str(tmp_path)], capsys)
    assert rc == 2 and out == ""
    assert one_line(err) == (
        "xv15 sim: --collective-step 0.6 takes the thrust lever from its trim 0.700 to 1.300, "
        "outside its travel 0 to 1"
    )
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------------------------
# Strict JSON
# ----------------------------------------------------------------------------------------------
def test_a_failed_trim_prints_strict_json_with_nulls_and_the_reason(monkeypatch, capsys):
    """Non-finite values of a failed trim are null (never NaN or Infinity tokens), and the record
    says why."""
    failed = SimpleNamespace(converged=False, message="max_iteration_reached", residual=math.inf)
    fake = SimpleNamespace(params=None, sweep=lambda conds: [failed] * len(conds))
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: fake)
    rec = {
        "converged": False,
        "residual": math.inf,
        "airspeed_kt": 40.0,
        "nacelle_deg": 90.0,
        "flap_deg": 40.0,
        "altitude_ft": 0.0,
        "weight_lb": 13000.0,
        "gamma_deg": 0.0,
        "turn_rate_deg_s": 0.0,
        "pitch_deg": math.nan,
        "thrust_per_rotor_lb": [np.float64(math.nan), -math.inf],
        "components": {"wing": {"X_lb": np.float32(math.nan)}},
    }
    monkeypatch.setattr(trim_mod, "summary", lambda params, r: dict(rec))
    rc, out, _, _ = run(["trim", "--airspeed-kt", "40,60", "--json"], capsys)
    assert rc == 1
    recs = strict_json(out)
    for r in recs:
        assert r["converged"] is False and r["pitch_deg"] is None and r["residual"] is None
        assert r["thrust_per_rotor_lb"] == [None, None]
        assert r["components"]["wing"]["X_lb"] is None
        assert "did not converge (solver: max_iteration_reached" in r["reason"]
        assert "null: residual, pitch_deg, thrust_per_rotor_lb[0]" in r["reason"]
    # The text form says it too, without a traceback.
    rc, out, err, _ = run(["trim", "--airspeed-kt", "40"], capsys)
    assert rc == 1 and "NOT CONVERGED (the trim did not converge" in out and err == ""


def test_a_failed_trim_short_of_power_says_so(monkeypatch):
    failed = SimpleNamespace(converged=False, message="", residual=2.1)
    rec = {"converged": False, "power_shp": 2259.0, "power_available_shp": 2152.0}
    monkeypatch.setattr(trim_mod, "summary", lambda params, r: dict(rec))
    reason = cli._trim_record(None, failed)["reason"]
    assert reason.endswith("the engines would give 2,259 shp, more than the 2,152 shp available")
    rec["power_shp"] = 2000.0  # enough power: no such claim
    assert "shp" not in cli._trim_record(None, failed)["reason"]


@pytest.mark.usefixtures("x64")
def test_a_real_trim_that_does_not_converge_prints_strict_json(trimmer, monkeypatch, capsys):
    """Airplane mode at 0 kt lies inside the domain and has no trim: the solver's NaNs come out
    as null, with the reason."""
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: trimmer)
    argv = ["trim", "--airspeed-kt", "0", "--nacelle-deg", "0", "--flap-deg", "0", "--json"]
    rc, out, _, _ = run(argv, capsys)
    assert rc == 1
    rec = strict_json(out)
    assert rec["converged"] is False and rec["reason"].startswith("the trim did not converge")
    assert "NaN" not in out and "Infinity" not in out


def test_strict_json_helpers():
    clean, nulled = xio.sanitise({"a": [1.0, math.nan], "b": {"c": np.float32(math.inf)}})
    assert clean == {"a": [1.0, None], "b": {"c": None}} and nulled == ["a[1]", "b.c"]
    assert strict_json(xio.dumps({"x": np.array([1.0, math.nan]), "p": xio.Path("f")})) == {
        "x": [1.0, None],
        "p": "f",
    }


# ----------------------------------------------------------------------------------------------
# Output folders and files
# ----------------------------------------------------------------------------------------------
def _read_only_folder(tmp_path, monkeypatch):
    """A folder no file can be created in. Root writes into any folder whatever its mode, so
    for root the probe meets the EACCES the kernel gives everyone else."""
    ro = tmp_path / "read-only"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        (ro / "probe").touch()
    except PermissionError:
        return ro
    (ro / "probe").unlink()
    real = xio.tempfile.TemporaryFile

    def temporary_file(*a, dir=None, **k):
        if dir is not None and os.path.samefile(dir, ro):
            raise PermissionError(13, "Permission denied", str(ro))
        return real(*a, dir=dir, **k)

    monkeypatch.setattr(xio.tempfile, "TemporaryFile", temporary_file)
    return ro


@pytest.mark.parametrize("where", ["read-only", "under a file"])
@pytest.mark.parametrize(
    "argv",
    [["demo", "--no-compare"], ["sim"], ["trim", "--corridor"], ["evaluate"], ["train"]],
)
def test_an_output_folder_that_cannot_be_written_fails_before_any_work(
    no_work, monkeypatch, capsys, tmp_path, where, argv
):
    if where == "read-only":
        out = _read_only_folder(tmp_path, monkeypatch)
    else:
        (tmp_path / "file").write_text("not a folder")
        out = tmp_path / "file" / "out"
    monkeypatch.setattr("xv15gym.rl.evaluate.compare", _refuse)
    rc, out_text, err, wall = run([*argv, "--out", str(out)], capsys)
    assert rc == 2 and out_text == ""
    line = one_line(err)
    assert line.startswith(f"xv15 {argv[0]}: cannot write into the output folder {out}"), line
    assert wall < FAST_S


def _refuse(*a, **k):
    raise AssertionError("work started for an unwritable output folder")


def test_atomic_writes_leave_the_old_file_or_the_whole_new_one(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), xio.atomic_path(target) as tmp:
        tmp.write_text("half a ne")
        raise KeyboardInterrupt
    assert target.read_text() == "old\n" and sorted(tmp_path.iterdir()) == [target]
    xio.write_text(target, "new\n")
    assert target.read_text() == "new\n" and sorted(tmp_path.iterdir()) == [target]
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # as a plain open() gives


def _demo_logs(n: int = 20) -> dict:
    from xv15gym.simulate import LOG_COLUMNS

    return {c: np.linspace(0.0, 1.0, n) for c, _ in LOG_COLUMNS + demo.DEMO_COLUMNS}


def test_sigint_while_the_demo_writes_leaves_no_partial_file(monkeypatch, capsys, tmp_path):
    """Ctrl-C while the comparison log is half written: exit 130, one line, the log written
    before it whole, the interrupted one absent, no temporary file left."""
    calls = []

    def write_csv(path, logs, cols=None):
        calls.append(path)
        with open(path, "w") as fh:
            fh.write("time_s\n0\n" if len(calls) == 1 else "time_s\n0")
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr("xv15gym.simulate.write_csv", write_csv)
    monkeypatch.setattr(demo, "_figures", lambda out, logs, cmp_logs: [])

    def run_demo(out, compare, scas, view):  # the flight is done; only the writing runs
        logs = _demo_logs()
        return demo.write_outputs(out, logs, logs)

    monkeypatch.setattr(demo, "run_demo", run_demo)
    rc, out, err, _ = run(["demo", "--out", str(tmp_path)], capsys)
    assert rc == 130 and out == "" and one_line(err) == "xv15: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.csv", "flight_columns.txt"]
    assert (tmp_path / "flight.csv").read_text() == "time_s\n0\n"


def test_a_real_sigint_inside_a_solver_callback_ends_as_an_interruption(monkeypatch, capsys):
    """SIGINT delivered during the solve, whose KeyboardInterrupt CasADi wraps in its own error
    (as it does for an exception in a Python callback), still ends as an interruption."""

    def sweep(conds):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(200):
                time.sleep(0.005)
        except KeyboardInterrupt as exc:
            raise RuntimeError("Error in Function::call for 'residual_newton' [Callback]") from exc
        raise AssertionError("SIGINT was not delivered")

    monkeypatch.setattr(
        trim_mod, "Trimmer", lambda *a, **k: SimpleNamespace(params=None, sweep=sweep)
    )
    handler = signal.getsignal(signal.SIGINT)
    rc, out, err, _ = run(["trim", "--json"], capsys)
    assert rc == 130 and out == "" and one_line(err) == "xv15: interrupted"
    assert signal.getsignal(signal.SIGINT) is handler  # restored


# ----------------------------------------------------------------------------------------------
# Data-file errors, --debug, and errors that are not the user's
# ----------------------------------------------------------------------------------------------
def test_a_data_error_is_one_line_and_debug_adds_the_traceback(capsys, tmp_path):
    argv = ["evaluate", "--policy", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]
    rc, _, err, _ = run(argv, capsys)
    assert rc == 2
    assert one_line(err) == f"xv15 evaluate: {tmp_path / 'missing'}.npz: policy file not found"
    for flags in (["--debug", *argv], [*argv, "--debug"]):
        rc, _, err, _ = run(flags, capsys)
        assert rc == 2 and err.startswith("Traceback (most recent call last)")
        assert "DataError" in err and err.strip().splitlines()[-1].startswith("xv15 evaluate: ")


def test_a_stale_gain_table_under_demo_is_one_line_before_the_flight(monkeypatch, capsys, tmp_path):
    import xv15gym.model.fcc as fcc

    monkeypatch.setattr(fcc, "data_fingerprint", lambda *a, **k: "0" * 64)
    monkeypatch.setattr(demo, "fly_demo", _refuse)
    rc, _, err, wall = run(["demo", "--no-compare", "--out", str(tmp_path)], capsys)
    line = one_line(err)
    assert rc == 2 and line.startswith("xv15 demo: ") and "stale" in line, line
    assert list(tmp_path.iterdir()) == [] and wall < 30.0


def test_an_error_that_is_not_the_users_keeps_its_traceback(monkeypatch):
    """A bug is not dressed as a user error: it propagates (Python prints the traceback)."""

    def broken(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(trim_mod, "Trimmer", broken)
    with pytest.raises(ZeroDivisionError):
        cli.main(["trim"])


def test_the_help_documents_the_exit_statuses(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for status in ("0 ", "1 ", "2 ", "130 "):
        assert f"\n  {status}" in text
    assert "--debug" in text


def test_demo_view_without_a_display_notes_it_on_stderr(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    demo._view(_demo_logs())
    out, err = capsys.readouterr()
    assert out == "" and "no display" in err
