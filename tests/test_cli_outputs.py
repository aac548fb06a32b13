"""What the ``xv15`` commands say and leave behind: progress on stderr only (stdout is the
result), the files a run writes named and replacing the previous run's as a set, the package's
gain table written only with ``design --install`` and only where it changes, help for every
option, ``linearize`` over a list, and a clean checkout that stays clean.

In-process (``cli.main``) with the slow work replaced by stand-ins: the trimmer, the demo's
pilot and aircraft (a jitted stand-in flight of 50 frames, so its compile and flight phases
still run) and the gain design. The real work is covered by test_cli.py, test_demo.py and
tests/control_design; this file takes seconds.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import shutil
import time
from pathlib import Path
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

import control_design.corridor as corridor
import control_design.design as D
import control_design.linearize as lin
import control_design.trim as trim_mod
from xv15gym import cli, demo
from xv15gym import io as xio
from xv15gym.model import units as U
from xv15gym.model.fcc import GAINS_FILE, PROVENANCE_FILE, check_provenance

ROOT = Path(__file__).resolve().parents[1]


def strict_json(text: str):
    """json.loads that refuses NaN and Infinity (Python's accepts them)."""

    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def run(argv, capsys) -> tuple[int, str, str]:
    """``xv15 argv`` in-process: (exit status, stdout, stderr)."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def progress_lines(err: str, command: str) -> list[str]:
    """stderr's lines, each of which must be the command's progress (nothing else there)."""
    lines = err.strip().splitlines()
    assert lines and all(ln.startswith(f"xv15 {command}: ") for ln in lines), err
    return lines


def listing(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


# ----------------------------------------------------------------------------------------------
# Stand-ins for the slow work
# ----------------------------------------------------------------------------------------------
class FakeTrimmer:
    """Converges everywhere at once; records the warm starts it was given."""

    params = None

    def __init__(self, fail_kt: float | None = None):
        self.fail_kt = fail_kt
        self.starts: list = []

    def trim(self, cond, z0=None):
        self.starts.append(None if z0 is None else float(z0[0]))
        ok = self.fail_kt is None or abs(cond.airspeed / U.KT - self.fail_kt) > 1e-6
        return SimpleNamespace(
            converged=ok,
            condition=cond,
            z=np.full(3, cond.airspeed),
            residual=0.0 if ok else 1.0,
            message="" if ok else "max_iteration_reached",
        )

    def sweep(self, conds, z0=None):
        return [self.trim(c, z0) for c in conds]

    def trim_min_power(self, cond):
        return self.trim(cond)


def _trim_summary(params, r) -> dict:
    """control_design.trim.summary's keys that the trim, corridor and sim outputs read."""
    c = r.condition
    return {
        "converged": r.converged,
        "residual": r.residual,
        "airspeed_kt": c.airspeed / U.KT,
        "nacelle_deg": float(np.degrees(c.nacelle)),
        "pitch_deg": 1.0,
        "long_stick_in": 5.0,
        "collective_deg": 10.0,
        "collective_stick_in": 4.0,
        "thrust_per_rotor_lb": [6500.0, 6500.0],
        "power_shp": 2000.0,
        "power_fraction_of_mcp": 0.6,
        "power_max_continuous_shp": 3300.0,
        "elevator_deg": 0.0,
        "rotor_rpm": 589.0,
    }


@pytest.fixture
def fake_trimmer(monkeypatch):
    tr = FakeTrimmer()
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: tr)
    monkeypatch.setattr(trim_mod, "summary", _trim_summary)
    monkeypatch.setattr(corridor, "summary", _trim_summary)
    # Three corridor points on two nacelle lines instead of 78.
    monkeypatch.setattr(
        corridor, "CORRIDOR", [(90.0, 40.0, np.array([0.0, 20.0])), (0.0, 0.0, np.array([150.0]))]
    )
    return tr


N_FRAMES = 50


def _fake_fly_demo(params, x0, c0, env, key, mission, consts, n_steps, config=None):
    """A jittable stand-in for the demo flight: every log column a ramp of N_FRAMES frames."""
    from xv15gym.simulate import LOG_COLUMNS

    ramp = jnp.linspace(0.0, 1.0, N_FRAMES)
    logs = {c: ramp for c, _ in LOG_COLUMNS + demo.DEMO_COLUMNS}
    logs["scas_on"] = jnp.full(N_FRAMES, 1.0 if mission.scas else 0.0)
    return x0, logs


def _fake_summary(logs, mission, exceed, *a, **k) -> dict:
    return {
        "scas_on": bool(mission.scas),
        "completed": True,
        "landed": True,
        "landing_distance_from_start_m": 10.0,
        "envelope_exceedances": [],
        "long_stick_activity": demo.stick_activity(logs),
        "schedule_clamped": False,
    }


@pytest.fixture
def fake_flight(monkeypatch):
    """The demo with its pilot and aircraft replaced; run_demo, run_flight (compile and fly) and
    the writing of the log and figures are the real ones."""
    zero = jnp.zeros(())
    monkeypatch.setattr(demo, "prepare", lambda mission: (zero, zero, zero, {}))
    monkeypatch.setattr(demo, "fly_demo", _fake_fly_demo)
    monkeypatch.setattr(demo, "_with_scas", lambda prep, on: prep)
    monkeypatch.setattr(demo, "check_envelope", lambda logs, env: [])
    monkeypatch.setattr(demo, "summarise", _fake_summary)


def _committed_record() -> dict:
    return json.loads(PROVENANCE_FILE.read_text(encoding="utf-8"))


def _attested(rec: dict) -> dict:
    keys = ("data_sha256", "data_files", "design_code_sha256", "design_targets", "points")
    return {k: rec[k] for k in keys} | {"trim_and_linearise_s": 1.0, "design_workers": 2}


@pytest.fixture
def fake_design(monkeypatch):
    """The gain design replaced by one that finds the committed table and record again; edit
    ``state["table"]`` or ``state["record"]`` to make it find something else."""
    state = {
        "table": GAINS_FILE.read_text(encoding="utf-8"),
        "record": _attested(_committed_record()),
    }

    def design_schedule(progress=True, keep_plants=False):
        return {
            "designs": [],
            "table": state["table"],
            "record": dict(state["record"]),
            "targets": {},
            "fcc_constants": {},
            "t0": time.perf_counter(),
        }

    monkeypatch.setattr(D, "design_schedule", design_schedule)
    return state


@pytest.fixture
def package_copy(monkeypatch, tmp_path):
    """``design --install`` pointed at copies of the committed gain table and record."""
    pkg = tmp_path / "package"
    pkg.mkdir()
    table, record = pkg / GAINS_FILE.name, pkg / PROVENANCE_FILE.name
    shutil.copy2(GAINS_FILE, table)
    shutil.copy2(PROVENANCE_FILE, record)
    monkeypatch.setattr(D, "GAINS_FILE", table)
    monkeypatch.setattr(D, "PROVENANCE_FILE", record)
    return table, record


def _stamp(*paths: Path) -> list[tuple[bytes, int]]:
    return [(p.read_bytes(), p.stat().st_mtime_ns) for p in paths]


# ----------------------------------------------------------------------------------------------
# Progress: stderr only, off by default where stderr is not a terminal
# ----------------------------------------------------------------------------------------------
class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_lines_bars_and_quiet(monkeypatch):
    """A log (not a terminal) gets lines: a phase, a bar's start, its count every LINE_EVERY_S
    and its end, the closing line with the files; a terminal gets tqdm's bar; off, nothing."""
    log = io.StringIO()
    p = xio.Progress("xv15 demo", stream=log)
    monkeypatch.setattr(xio, "LINE_EVERY_S", 0.0)
    with p.active():
        assert xio.progress() is p
        xio.progress().phase("flight, SCAS on: compile")
        for _ in xio.progress().iterate(range(3), "trim"):
            pass
    assert xio.progress() is not p and not xio.progress().enabled
    p.wrote(Path("out/demo"), [Path("out/demo/flight.csv")], [Path("out/demo/stick.png")])
    p.done()
    lines = log.getvalue().splitlines()
    assert lines[0] == "xv15 demo: flight, SCAS on: compile ..."
    assert lines[1] == "xv15 demo: trim, 3 points ..."
    assert lines[2].startswith("xv15 demo: trim: 1 of 3 points in ")
    assert lines[4].startswith("xv15 demo: trim: 3 of 3 points in ")
    assert lines[5].startswith("xv15 demo: done in ")
    assert lines[6] == "xv15 demo: wrote 1 file in out/demo: flight.csv"
    assert "removed the previous run's stick.png" in lines[7]
    term = Terminal()
    with xio.Progress("xv15 trim", stream=term).bar(2, "trim") as bar:
        bar.update(2)
    assert "\r" in term.getvalue() and "2/2" in term.getvalue()  # tqdm's redraws
    quiet = io.StringIO()
    off = xio.Progress("xv15 trim", enabled=False, stream=quiet)
    off.phase("x")
    with off.bar(2, "trim") as bar:
        bar.update()
    off.done()
    assert quiet.getvalue() == ""


def test_demo_json_alone_on_stdout_progress_on_stderr(fake_flight, capsys, tmp_path):
    """stdout is the JSON summary and nothing else; with --progress stderr tells each phase
    (start, compile, flight, log and figures) and ends naming the files; by default (stderr
    not a terminal, as under pytest) and with --quiet stderr stays empty."""
    out = tmp_path / "demo"
    rc, stdout, err = run(["demo", "--out", str(out), "--progress"], capsys)
    assert rc == 0
    summ = strict_json(stdout)
    lines = progress_lines(err, "demo")
    text = "\n".join(lines)
    for phase in (
        "start: the trim library's hover",
        "flight, SCAS on: compile",
        "flight, SCAS on: fly",
        "flight, SAS only: compile",
        "flight, SAS only: fly",
        "log and figures",
        "done in ",
    ):
        assert phase in text, phase
    assert lines[-1].startswith(f"xv15 demo: wrote {len(summ['files'])} files in {out}: ")
    for quiet in ([], ["--quiet"], ["--quiet", "--progress"], ["-q"]):
        rc, stdout, err = run(["demo", "--no-compare", "--out", str(out), *quiet], capsys)
        assert rc == 0 and err == "" and strict_json(stdout)["files"]


# ----------------------------------------------------------------------------------------------
# Output folders: a run's files replace the previous run's as a set
# ----------------------------------------------------------------------------------------------
def test_demo_no_compare_after_a_full_demo_leaves_no_stale_files(fake_flight, capsys, tmp_path):
    out = tmp_path / "demo"
    rc, stdout, _ = run(["demo", "--out", str(out)], capsys)
    full = strict_json(stdout)["files"]
    assert rc == 0 and {Path(f).name for f in full} >= {"flight_compare.csv", "stick_activity.png"}
    assert listing(out) == {Path(f).name for f in full} | {xio.MANIFEST}
    (out / "notes.txt").write_text("the user's own file")
    rc, stdout, err = run(["demo", "--no-compare", "--out", str(out), "--progress"], capsys)
    again = strict_json(stdout)["files"]
    assert rc == 0 and len(again) == len(full) - 2
    assert listing(out) == {Path(f).name for f in again} | {xio.MANIFEST, "notes.txt"}
    assert "removed the previous run's flight_compare.csv, stick_activity.png" in err
    manifest = json.loads((out / xio.MANIFEST).read_text())
    assert manifest["files"] == [Path(f).name for f in again]
    assert manifest["written_by"] == f"xv15 demo --no-compare --out {out} --progress"


def test_replace_outputs_removes_only_the_previous_sets_files_inside_the_folder(tmp_path):
    out, outside = tmp_path / "out", tmp_path / "outside.txt"
    (out / "figures").mkdir(parents=True)
    for name in ("a.csv", "b.csv", "figures/f1.png"):
        (out / name).write_text(name)
    outside.write_text("not ours")
    listed = ["a.csv", "b.csv", "figures/f1.png", "../outside.txt", str(outside), "missing.png"]
    (out / xio.MANIFEST).write_text(json.dumps({"written_by": "xv15 x", "files": listed}))
    removed = xio.replace_outputs(out, [out / "a.csv"], "xv15 y")
    assert sorted(p.name for p in removed) == ["b.csv", "f1.png"]
    assert listing(out) == {"a.csv", xio.MANIFEST} and outside.read_text() == "not ours"
    assert not (out / "figures").exists()  # emptied by the set, so removed
    (out / xio.MANIFEST).write_text("{not json")  # a broken manifest removes nothing
    (out / "c.csv").write_text("c")
    assert xio.replace_outputs(out, [out / "c.csv"], "xv15 z") == []
    assert listing(out) == {"a.csv", "c.csv", xio.MANIFEST}


# ----------------------------------------------------------------------------------------------
# trim: points, corridor, library
# ----------------------------------------------------------------------------------------------
def test_trim_sweep_counts_each_point_and_warm_starts(fake_trimmer, capsys):
    rc, stdout, err = run(["trim", "--airspeed-kt", "0,20,40", "--json", "--progress"], capsys)
    assert rc == 0 and len(strict_json(stdout)) == 3
    lines = progress_lines(err, "trim")
    assert lines[0].startswith("xv15 trim: set up the trim solver")
    assert "xv15 trim: trim, 3 points ..." in lines
    assert any(ln.startswith("xv15 trim: trim: 3 of 3 points in ") for ln in lines)
    # Each point starts from the last converged one, as Trimmer.sweep does.
    assert fake_trimmer.starts == [None, 0.0, pytest.approx(20 * U.KT)]


def test_trim_corridor_prints_its_result_and_names_its_files(fake_trimmer, capsys, tmp_path):
    out = tmp_path / "corridor"
    rc, stdout, err = run(["trim", "--corridor", "--out", str(out)], capsys)
    assert rc == 0 and err == ""
    table, figure = out / "corridor.csv", out / "corridor.png"
    assert len(stdout.strip().splitlines()) == 1  # the counts and both files
    assert "3 of 3 points converged (100%)" in stdout
    assert f"table {table}, figure {figure}" in stdout
    assert table.is_file() and figure.is_file()
    rc, stdout, err = run(["trim", "--corridor", "--json", "--progress", "--out", str(out)], capsys)
    rec = strict_json(stdout)
    assert rc == 0 and rec["files"] == [str(table), str(figure)]
    text = "\n".join(progress_lines(err, "trim"))
    assert "corridor trim, 3 points" in text and "table and figure" in text
    assert f"wrote 2 files in {out}: corridor.csv, corridor.png" in text


def test_trim_library_names_the_files_it_wrote(monkeypatch, fake_trimmer, capsys):
    import control_design.trim_library as tl

    res = {"points": 65, "library": "lib.json", "provenance": "lib.prov.json", "wall_s": 1.0}
    monkeypatch.setattr(tl, "generate", lambda **k: dict(res, written=False))
    rc, stdout, _ = run(["trim", "--library", "--json"], capsys)
    assert rc == 0 and strict_json(stdout)["files"] == []
    monkeypatch.setattr(tl, "generate", lambda **k: dict(res, written=True))
    rc, stdout, _ = run(["trim", "--library", "--json"], capsys)
    assert strict_json(stdout)["files"] == ["lib.json", "lib.prov.json"]


# ----------------------------------------------------------------------------------------------
# linearize over a list of conditions
# ----------------------------------------------------------------------------------------------
def _fake_linearize(params, r):
    n = len(lin.STATE_NAMES)
    a = -np.diag(np.arange(1.0, n + 1.0)) * (1.0 + r.condition.airspeed)
    return a, np.zeros((n, len(lin.INPUT_NAMES))), np.zeros(n), np.zeros(len(lin.INPUT_NAMES))


def test_linearize_gives_one_mode_table_per_airspeed(fake_trimmer, monkeypatch, capsys):
    monkeypatch.setattr(lin, "linearize", _fake_linearize)
    rc, stdout, _ = run(["linearize", "--airspeed-kt", "0,40", "--json"], capsys)
    recs = strict_json(stdout)
    assert rc == 0 and isinstance(recs, list) and len(recs) == 2
    assert [r["condition"]["airspeed_kt"] for r in recs] == [0.0, 40.0]
    for r in recs:
        assert r["converged"] and len(r["modes"]) == len(r["states"]) == len(lin.STATE_NAMES)
    # Each airspeed its own linear model (here the eigenvalues scale with the airspeed).
    assert recs[0]["modes"][0]["real"] != recs[1]["modes"][0]["real"]
    rc, stdout, _ = run(["linearize", "--airspeed-kt", "0,40"], capsys)
    heads = [ln for ln in stdout.splitlines() if ln.endswith("flap 40 deg")]
    assert heads == ["0 kt, nacelle 90 deg, flap 40 deg", "40 kt, nacelle 90 deg, flap 40 deg"]
    assert stdout.count("eigenvalue") == 2
    # One airspeed: one record (not a list), as before.
    rc, stdout, _ = run(["linearize", "--airspeed-kt", "40", "--json"], capsys)
    assert rc == 0 and isinstance(strict_json(stdout), dict)


def test_linearize_reports_a_point_that_does_not_trim(monkeypatch, capsys):
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: FakeTrimmer(fail_kt=40.0))
    monkeypatch.setattr(lin, "linearize", _fake_linearize)
    rc, stdout, err = run(["linearize", "--airspeed-kt", "0,40", "--json"], capsys)
    ok, bad = strict_json(stdout)
    assert rc == 1 and ok["converged"] and ok["modes"]
    assert bad["converged"] is False and bad["modes"] is None
    assert "did not converge (max_iteration_reached)" in bad["reason"]
    assert err.strip() == f"xv15 linearize at 40 kt: {bad['reason']}"


# ----------------------------------------------------------------------------------------------
# design: --out, and the package's table only with --install, only where it changes
# ----------------------------------------------------------------------------------------------
def test_design_writes_to_out_and_leaves_the_package_alone(fake_design, capsys, tmp_path):
    before = _stamp(GAINS_FILE, PROVENANCE_FILE)
    out = tmp_path / "design"
    rc, stdout, err = run(["design", "--out", str(out), "--progress"], capsys)
    rec = strict_json(stdout)
    assert rc == 0 and rec["installed"] is None
    assert rec["files"] == [str(out / GAINS_FILE.name), str(out / PROVENANCE_FILE.name)]
    assert rec["gain_table"] == rec["files"][0] and rec["provenance"] == rec["files"][1]
    assert (out / GAINS_FILE.name).read_bytes() == GAINS_FILE.read_bytes()
    check_provenance(out / GAINS_FILE.name, out / PROVENANCE_FILE.name)  # a true record
    assert _stamp(GAINS_FILE, PROVENANCE_FILE) == before
    assert f"wrote 2 files in {out}" in err


def test_design_install_touches_only_what_changes(fake_design, package_copy, capsys, tmp_path):
    table, record = package_copy
    argv = ["design", "--install", "--out", str(tmp_path / "design")]
    # The same table and the same attested record: nothing written (date, version and wall
    # times of a run are no reason to rewrite a tracked file).
    before = _stamp(table, record)
    rc, stdout, _ = run(argv, capsys)
    rec = strict_json(stdout)
    assert rc == 0 and rec["installed"]["action"] == "unchanged"
    assert _stamp(table, record) == before and str(table) not in rec["files"]
    # The same table from changed design code: the record is this run's (the new fingerprint
    # with the date and version of the run that found it), the table is left alone.
    fake_design["record"]["design_code_sha256"] = "1" * 64
    rc, stdout, _ = run(argv, capsys)
    rec = strict_json(stdout)
    assert rec["installed"]["action"] == "record updated" and rec["files"][-1] == str(record)
    assert _stamp(table) == before[:1]
    new = json.loads(record.read_text())
    assert (
        new["design_code_sha256"] == "1" * 64 and new["date_utc"] >= _committed_record()["date_utc"]
    )
    assert check_provenance(table, record)["gain_table_sha256"] == new["gain_table_sha256"]
    # A different table: both written, the record hashing the new table.
    fake_design["table"] = fake_design["table"].replace("# FCC gain", "# The FCC gain", 1)
    rc, stdout, _ = run(argv, capsys)
    rec = strict_json(stdout)
    assert rec["installed"]["action"] == "installed"
    assert rec["files"][-2:] == [str(table), str(record)]
    assert table.read_text() == fake_design["table"]
    check_provenance(table, record)


def test_design_check_and_install_exclude_each_other(capsys):
    rc, _, err = run(["design", "--check", "--install"], capsys)
    assert rc == 2 and "not allowed with argument" in err


# ----------------------------------------------------------------------------------------------
# Help
# ----------------------------------------------------------------------------------------------
UNITS = {"-kt": "kt", "-deg": "deg", "-ft": "ft", "-lb": "lb", "-deg-s": "deg/s"}


def _subparsers():
    parser = cli.build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return parser, sub


def test_every_option_has_help_with_its_unit_and_default():
    parser, sub = _subparsers()
    seen = 0
    for name, p in [("xv15", parser), *sub.choices.items()]:
        fmt = p._get_formatter()
        for a in p._actions:
            if not a.option_strings or a.help == argparse.SUPPRESS or "-h" in a.option_strings:
                continue
            opt = a.option_strings[-1]
            text = fmt._get_help_string(a)
            assert text.strip(), f"xv15 {name} {opt} has no help"
            unit = next((u for s, u in UNITS.items() if opt.endswith(s)), None)
            if unit:
                assert unit in text, f"xv15 {name} {opt}: no unit ({unit}) in {text!r}"
            if not any(a.default is v for v in (None, False, True, argparse.SUPPRESS)):
                assert "default" in text, f"xv15 {name} {opt}: no default in {text!r}"
            seen += 1
    assert seen > 50
    trim_help = sub.choices["trim"].format_help()
    for shown in ("--flap-deg DEG", "halfway, the larger", "--weight-lb LB", "--json"):
        assert shown in " ".join(trim_help.split()), shown


@pytest.mark.parametrize(
    "argv, flap_deg",
    [
        (["--nacelle-deg", "0"], 0.0),  # airplane mode: flaps up, not the hover's 40
        (["--nacelle-deg", "5"], 0.0),  # nearest the corridor's 0 deg
        (["--nacelle-deg", "15"], 20.0),  # halfway between 0 and 30: the larger flap
        (["--nacelle-deg", "30"], 20.0),
        (["--nacelle-deg", "50"], 40.0),
        (["--nacelle-deg", "60"], 40.0),
        ([], 40.0),  # nacelle 90 by default
        (["--nacelle-deg", "0", "--flap-deg", "20"], 20.0),  # given: as given
    ],
)
def test_the_trims_flap_defaults_to_the_corridors_setting_for_the_nacelle(argv, flap_deg):
    args = cli.build_parser().parse_args(["trim", "--airspeed-kt", "150", *argv])
    (cond,) = cli._conditions(args)
    assert cond.flap == pytest.approx(np.radians(flap_deg))
    assert cli._condition_record(args, 150.0)["flap_deg"] == flap_deg


def test_sim_is_described_as_what_it_does():
    _, sub = _subparsers()
    text = sub.choices["sim"].format_help() + next(
        a.help for a in sub._choices_actions if a.dest == "sim"
    )
    assert "headless demo" not in text
    assert "hover trim" in text.lower() and "thrust-lever step" in text


# ----------------------------------------------------------------------------------------------
# A clean checkout stays clean
# ----------------------------------------------------------------------------------------------
def _tree(*folders: Path) -> dict[str, str]:
    return {
        p.relative_to(ROOT).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for f in folders
        for p in sorted(f.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
    }


# The stand-in design keeps no plants: the report skips its figures, with a warning each.
@pytest.mark.filterwarnings("ignore:.*skipped:RuntimeWarning")
def test_the_readme_commands_that_write_leave_the_package_untouched(
    fake_trimmer, fake_flight, fake_design, capsys, tmp_path
):
    """The README's commands that write (the demo into out/, design without --install, the
    trims and the corridor sweep) change no file of the package or of control_design/."""
    before = _tree(ROOT / "xv15gym", ROOT / "control_design")
    for argv in (
        ["demo", "--out", str(tmp_path / "demo")],
        ["demo", "--sas-only", "--no-compare", "--out", str(tmp_path / "demo")],
        ["design", "--out", str(tmp_path / "design")],
        ["design", "--report", str(tmp_path / "hq"), "--out", str(tmp_path / "design")],
        ["trim", "--airspeed-kt", "0,40,80", "--json"],
        ["trim", "--corridor", "--out", str(tmp_path / "corridor")],
    ):
        rc, _, _ = run(argv, capsys)
        assert rc == 0, argv
    assert _tree(ROOT / "xv15gym", ROOT / "control_design") == before


@pytest.mark.slow
def test_the_real_demo_and_trim_leave_the_package_untouched(trimmer, monkeypatch, capsys, tmp_path):
    """The same without stand-ins for the demo flight and a trim (about a minute): nothing they
    read or compile is written back into the package."""
    monkeypatch.setattr(trim_mod, "Trimmer", lambda *a, **k: trimmer)
    before = _tree(ROOT / "xv15gym", ROOT / "control_design")
    rc, stdout, err = run(["demo", "--no-compare", "--out", str(tmp_path / "demo")], capsys)
    assert rc in (0, 1) and err == "" and strict_json(stdout)["files"]
    rc, stdout, _ = run(["trim", "--airspeed-kt", "0", "--json"], capsys)
    assert rc == 0 and strict_json(stdout)["converged"]
    assert _tree(ROOT / "xv15gym", ROOT / "control_design") == before
