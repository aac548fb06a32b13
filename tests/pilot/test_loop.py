"""The piloted loop (``xv15 play``) and the replay (``xv15 replay``): a scripted session in real
time streaming to a loopback FlightGear receiver and logging; a person's session flown with an
SDL virtual joystick (an unplug centres the stick); the CLI's contract for scripted runs; logs
played back; bad input."""

from __future__ import annotations

import csv
import json
import math
import time

import numpy as np
import pytest

from xv15gym import cli
from xv15gym.pilot import flightgear as fg
from xv15gym.pilot.loop import PlayOptions, Session, log_columns
from xv15gym.pilot.replay import LogError, read_log, replay

RATE = 60.0


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """A 2 s scripted session in real time, streamed to a loopback receiver, logged."""
    rx = fg.Listener()
    log = tmp_path_factory.mktemp("play") / "flight.csv"
    opts = PlayOptions(
        rate_hz=RATE,
        headless=True,
        autopilot="demo",
        duration_s=2.0,
        flightgear=f"127.0.0.1:{rx.port}",
        log=log,
    )
    session = Session(opts)
    # The socket buffers hold the 2 s of packets: read them after the flight (a reading thread
    # would share the GIL with the loop it measures).
    summary = session.run()
    fdm, gen = rx.close()
    yield summary, log, fdm, gen


def test_a_scripted_session_flies_in_real_time_and_logs_every_frame(scripted):
    summary, log, *_ = scripted
    assert summary["frames"] == int(2.0 * RATE) and summary["ended"] == "duration"
    assert summary["overruns"] <= 2  # a shared CI host may miss a slot; never more
    assert summary["frame_period_mean_ms"] == pytest.approx(1e3 / RATE, rel=0.05)
    for k in ("frame_compute_mean_ms", "frame_compute_p99_ms", "frame_compute_max_ms"):
        assert 0.0 < summary[k] < 1e3 / RATE
    with log.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [c for c, _ in log_columns()]
    # The first frame (the compile's) is flown and logged too.
    assert len(rows) - 1 == summary["log_rows"] == summary["frames"] + 1
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.allclose(np.diff(t), 1.0 / RATE, atol=1e-4)
    # The scripted pilot raises the lever from full down and the struts extend.
    lever = np.array([float(r[rows[0].index("collective_lever")]) for r in rows[1:]])
    h = np.array([float(r[rows[0].index("height_agl_ft")]) for r in rows[1:]])
    assert lever[-1] > lever[0] + 0.05 and h[-1] > h[0]


def test_the_flightgear_packets_decode_to_the_logged_state(scripted):
    summary, log, fdm, gen = scripted
    assert summary["flightgear_packets"] == summary["frames"] + 1
    assert summary["flightgear_send_errors"] == 0
    assert len(fdm) >= 0.95 * summary["flightgear_packets"] and len(gen) == len(fdm)
    last = fg.unpack_native_fdm(fdm[-1])
    assert last["version"] == 24 and len(fdm[-1]) == 408
    row = {k: v[-1] for k, v in read_log(log).items()}
    o = fg.origin("PHNL")
    lat, lon, alt = fg.geodetic(row["north_m"], row["east_m"], row["height_agl_m"], o)
    assert last["latitude"] == pytest.approx(lat, abs=1e-9)
    assert last["longitude"] == pytest.approx(lon, abs=1e-9)
    assert last["altitude"] == pytest.approx(alt, abs=1e-3)
    for name, col in (("phi", "phi_deg"), ("theta", "theta_deg"), ("psi", "psi_deg")):
        assert last[name] == pytest.approx(math.radians(row[col]), abs=2e-5)
    g = fg.unpack_generic(gen[-1])
    assert any(v == pytest.approx(row["rotor_rpm"], rel=1e-5) for v in g.values())


def test_a_person_flies_with_a_virtual_stick_and_an_unplug_centres_it(pg, make_stick):
    stick = make_stick("Virtual Flight Stick", naxes=4, nbuttons=8, nhats=1)
    session = Session(PlayOptions(rate_hz=RATE, start="hover", headless=False, log=None))
    try:
        assert session.window is not None and session.inputs is not None
        session.reset()
        centre = session.inputs.cockpit.long_stick
        lever = session.inputs.cockpit.lever
        stick.set_axis(1, -0.5)  # pushed forward (Linux: forward is negative)
        stick.set_axis(2, 2.0 * (1.0 - lever) - 1.0)  # the throttle where the trim has it
        for _ in range(10):
            assert session.frame()
        held = session.inputs.cockpit.long_stick
        assert held > centre + 0.3
        assert session.info["long_stick"] == pytest.approx(held, abs=1e-6)
        assert session.message == ""
        stick.detach()
        for _ in range(3):
            session.frame()
        assert "unplugged" in session.message
        assert session.info["long_stick"] == pytest.approx(centre, abs=1e-6)
        assert session.info["lever"] == pytest.approx(session.inputs.cockpit.lever, abs=1e-6)
    finally:
        session.close()
        pg.display.init()  # the window's close quits the video subsystem the fixtures use


@pytest.mark.filterwarnings("ignore:one_core_runtime")
def test_the_cli_contract_for_scripted_runs(capsys, tmp_path):
    rx = fg.Listener()
    try:
        status = cli.main(
            [
                "play",
                "--headless",
                "--duration",
                "1",
                "--autopilot",
                "demo",
                "--flightgear",
                f"127.0.0.1:{rx.port}",
                "--stats",
                "--json",
                "--log",
                str(tmp_path / "f.csv"),
            ]
        )
    finally:
        received, _ = rx.close()
    assert status == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    summary = json.loads(last)
    for k in (
        "frames",
        "overruns",
        "frame_compute_mean_ms",
        "frame_compute_p99_ms",
        "frame_compute_max_ms",
    ):
        assert k in summary
    assert summary["frames"] == int(RATE) and len(received) >= 0.95 * (summary["frames"] + 1)


def test_replay_plays_a_session_log_and_a_demo_style_log(scripted, tmp_path):
    _, log, *_ = scripted
    rx = fg.Listener()
    out = fg.FlightGearOutput(("127.0.0.1", rx.port), 25, ("127.0.0.1", rx.port + 1))
    try:
        t0 = time.perf_counter()
        s = replay(log, speed=4.0, headless=True, flightgear=out)
        wall = time.perf_counter() - t0
    finally:
        out.close()
        got, _ = rx.close()
    n = s["rows"]
    assert s["flightgear_packets"] == n and len(got) >= 0.95 * n
    assert len(got[0]) == 552 and fg.unpack_native_fdm(got[0])["version"] == 25
    # Paced at 4 x the log's rate (reading the log and the aircraft's data come first).
    assert s["frame_period_mean_ms"] == pytest.approx(1e3 / RATE / 4.0, rel=0.1)
    assert wall > s["log_time_s"] / 4.0
    # A log with the demo's core columns only (LOG_COLUMNS) plays with its rates derived.
    from xv15gym.simulate import LOG_COLUMNS

    cols = [c for c, _ in LOG_COLUMNS]
    data = read_log(log)
    small = tmp_path / "small.csv"
    with small.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in range(data["time_s"].size):
            w.writerow([f"{data[c][i]:.9g}" for c in cols])
    filled = read_log(small)
    v_down = filled["v_down_m_s"][5:-5]
    assert np.allclose(v_down, data["v_down_m_s"][5:-5], atol=0.05)
    s2 = replay(small, headless=True, realtime=False)
    assert s2["rows"] == n


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "no data rows"),
        ("time_s,north_m\n0,1\n", "missing column"),
        ("time_s,north_m,east_m,altitude_ft,phi_deg,theta_deg,psi_deg\n0,0,0,x,0,0,0\n", "number"),
        (
            "time_s,north_m,east_m,altitude_ft,phi_deg,theta_deg,psi_deg\n1,0,0,0,0,0,0\n"
            "0,0,0,0,0,0,0\n",
            "does not increase",
        ),
    ],
)
def test_bad_logs_are_refused_naming_the_file(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(LogError, match=match) as e:
        read_log(p)
    assert "bad.csv" in str(e.value)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["replay", "no-such-log.csv"], "no-such-log.csv"),
        (
            ["play", "--headless", "--autopilot", "demo", "--flightgear", "no-such-host.invalid"],
            "--flightgear",
        ),
        (["play", "--headless", "--autopilot", "demo", "--flightgear", "1.2.3.4:99999"], "port"),
        (["play", "--headless"], "--duration"),
    ],
)
def test_bad_command_lines_fail_in_one_line_before_any_compile(capsys, argv, match):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err


def test_the_demo_pilot_flies_the_whole_mission_through_the_loop(tmp_path):
    """The scripted pilot, as the policy of XV15-Free-v0 at 60 Hz (not paced): take-off,
    conversion, cruise, the turn back, reconversion and a landing near the start, within the
    envelope and without a crash, as `xv15 demo` flies it at 50 Hz."""
    opts = PlayOptions(
        rate_hz=RATE,
        headless=True,
        autopilot="demo",
        duration_s=420.0,
        realtime=False,
        log=tmp_path / "mission.csv",
    )
    summary = Session(opts).run()
    assert summary["autopilot_phase"] == "landed" and summary["ended"] == "duration"
    d = read_log(tmp_path / "mission.csv")
    air = np.flatnonzero(d["weight_on_wheels"] < 0.5)
    touchdown = air[-1] + 1
    assert d["nacelle_deg"].min() < 1.0 and d["cas_kt"].max() > 180.0
    assert math.hypot(d["north_m"][touchdown], d["east_m"][touchdown]) < 40.0
    assert d["crash_code"].max() == 0.0 and d["envelope_exceeded"].max() == 0.0


def test_tab_moves_on_to_the_next_start_and_r_resets_to_it(pg):
    session = Session(PlayOptions(rate_hz=RATE, start="ground", headless=False, log=None))
    try:
        session.reset()
        for _ in range(3):
            session.frame()
        assert session.info["weight_on_wheels"] > 0.5
        for kind in (pg.KEYDOWN, pg.KEYUP):
            pg.event.post(pg.event.Event(kind, key=pg.K_TAB, mod=0, unicode="\t", scancode=0))
        session.frame()
        session.frame()
        assert session.opts.start == "hover"
        assert session.info["height_agl_m"] == pytest.approx(100.0 * 0.3048, abs=0.5)
        assert session.info["time_s"] < 0.1  # a new episode
    finally:
        session.close()
        pg.display.init()


def test_an_engine_failure_and_the_stall_warning_show_on_the_display():
    # A failure the instructor did not give (the env's engine_failure keywords) reaches the
    # display's message through the step's info, as Ctrl+1/Ctrl+2's failures do.
    opts = PlayOptions(
        rate_hz=RATE,
        headless=True,
        autopilot="demo",
        realtime=False,
        log=None,
        env_kwargs={"engine_failure": "right", "engine_failure_s": 0.02},
    )
    session = Session(opts)
    try:
        session.reset()
        session.frame()
        assert "ENGINE OUT" not in session._message(False)
        for _ in range(3):
            session.frame()
        assert session.info["engine_failed_right"] == 1.0
        assert session.info["engine_failed_left"] == 0.0
        assert "RIGHT ENGINE OUT" in session._message(False)
        assert "LEFT ENGINE OUT" not in session._message(False)
        # The stall warning of the step's info (envs.envelope.stall_warning) shows the same way.
        assert session.info["stall_warning"] == 0.0 and "STALL" not in session._message(False)
        session.info = {**session.info, "stall_warning": 1.0}
        assert "STALL" in session._message(False)
    finally:
        session.close()
