"""The piloted mode's real-time loop (``xv15 play``): a person (or a scripted pilot) flies
``XV15-Free-v0`` through its Gymnasium API, one env step per frame, paced against the wall
clock.

Each frame: the input devices' events (``inputs``), the cockpit's action, one ``env.step`` (the
FCC and the model's step in one jitted call), the flight display, the FlightGear packets and the
log's row. The frame time is the env's model step (``frame_hz``, 60 Hz by default; 50 Hz as in
the seed paper), so simulated time runs with the wall clock.

Overruns: a frame whose work ends after its slot (1 / rate) is counted as an overrun and the
loop does not try to catch up (no double steps): the next frame starts at once and the lost
time is dropped, so the simulation falls behind the wall clock by it rather than speeding up.
Pacing sleeps to about a millisecond before the deadline and waits out the rest, since a
sleep's wake-up can be late by a scheduler tick.

Frame compute time (the figure of ``--stats``) is the work of a frame: input, step, display,
packets and log, without the wait. The statistics: frames, overruns, compute mean, p99 and
maximum, and the jitter of the frame period (its standard deviation and largest deviation).
"""

from __future__ import annotations

import gc
import math
import operator
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from xv15gym.io import atomic_path

ENV_ID = "XV15-Free-v0"
# A sleep ends up to about a scheduler tick late: sleep to this far before the deadline, then
# wait out the rest.
SPIN_S = 0.0015


def log_columns() -> list[tuple[str, str]]:
    """The piloted flight log's columns with their meaning: the demo's (``simulate``) and
    the display's and FlightGear's values (``tasks.FREE_EXTRA``)."""
    from xv15gym.envs.tasks import FREE_EXTRA
    from xv15gym.simulate import LOG_COLUMNS, PILOT_COLUMNS

    return [*LOG_COLUMNS, *PILOT_COLUMNS, *FREE_EXTRA]


@dataclass
class PlayOptions:
    """What ``xv15 play`` was asked for (the CLI's options, checked there)."""

    rate_hz: float = 60.0
    start: str = "ground"
    duration_s: float | None = None  # None: until quit (or the autopilot's crash)
    headless: bool = False
    autopilot: str | None = None
    flightgear: str | None = None  # native-fdm "HOST:PORT"
    fg_version: int = 24
    fg_generic: str | None = None  # generic-protocol "HOST:PORT" (default: native port + 1)
    airport: str = "PHNL"
    bindings: Path | None = None
    log: Path | None = None
    realtime: bool = True
    scas: bool = True
    wind_kt: float = 0.0
    turbulence: str | float = "none"
    window_size: tuple[int, int] = (800, 600)
    seed: int = 0
    env_kwargs: dict = field(default_factory=dict)
    # An open FlightGear output to use instead of opening one from ``flightgear`` (the CLI
    # checks the address before the compile and hands its output on).
    fg_output: Any = None


class FrameStats:
    """Frame compute times and periods (ns), counted as the loop runs."""

    def __init__(self, rate_hz: float):
        self.period_ns = int(round(1e9 / rate_hz))
        self.compute: list[int] = []
        self.periods: list[int] = []
        self.overruns = 0
        self.paused_frames = 0
        self._last_start: int | None = None
        # Each part of a frame's work (Session.frame), ns per frame.
        self.parts: dict[str, list[int]] = {}
        self._counting = False

    def part(self, **ns: int) -> None:
        """Add the parts' times of the frame being recorded (from the second frame on)."""
        if self._counting:
            for k, v in ns.items():
                self.parts.setdefault(k, []).append(v)

    def frame(self, start_ns: int, end_ns: int, deadline_ns: int) -> bool:
        """Record one frame; returns whether it overran its slot."""
        self._counting = True
        self.compute.append(end_ns - start_ns)
        if self._last_start is not None:
            self.periods.append(start_ns - self._last_start)
        self._last_start = start_ns
        over = end_ns > deadline_ns
        self.overruns += int(over)
        return over

    def summary(self) -> dict[str, Any]:
        c = np.asarray(self.compute, dtype=np.float64) / 1e6
        p = np.asarray(self.periods, dtype=np.float64) / 1e6
        nominal = self.period_ns / 1e6

        def q(a, f):
            return float(f(a)) if a.size else None

        return {
            "frames": int(c.size),
            "overruns": int(self.overruns),
            "rate_hz": 1e3 / nominal,
            "frame_compute_mean_ms": q(c, np.mean),
            "frame_compute_p99_ms": q(c, lambda a: np.percentile(a, 99)),
            "frame_compute_max_ms": q(c, np.max),
            "frame_period_mean_ms": q(p, np.mean),
            "frame_period_jitter_ms": q(p, np.std),
            "frame_period_max_deviation_ms": q(p, lambda a: np.max(np.abs(a - nominal))),
            # Where the time goes: each part's mean and 99th percentile, ms.
            "frame_parts_ms": {
                k: {
                    "mean": float(np.mean(v)) / 1e6,
                    "p99": float(np.percentile(v, 99)) / 1e6,
                }
                for k, v in self.parts.items()
                if v
            },
        }


class FlightLog:
    """The session's CSV log, a row per frame, streamed to a temporary file beside ``path``
    and renamed over it when the session ends (an interrupted session leaves the last whole
    log, not a truncated one)."""

    def __init__(self, path: Path):
        self.columns = [c for c, _ in log_columns()]
        self.path = Path(path)
        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        self._fh = open(tmp, "w", buffering=1 << 16)  # noqa: SIM115 - closed in close()
        self._fh.write(",".join(self.columns) + "\n")
        self._fmt = ",".join(["%.6g"] * len(self.columns)) + "\n"
        self._row = operator.itemgetter(*self.columns)
        self.rows = 0

    def write(self, info: dict) -> None:
        self._fh.write(self._fmt % self._row(info))
        self.rows += 1

    def close(self, ok: bool = True) -> None:
        if self._fh.closed:
            return
        self._fh.close()
        if ok:
            self._ctx.__exit__(None, None, None)
        else:
            self._ctx.__exit__(RuntimeError, RuntimeError("session failed"), None)


def readout_from(info: dict, frame_ms: float | None, message: str):
    """The flight display's :class:`~xv15gym.display.Readout` of a step's ``info`` (or a log
    row)."""
    from xv15gym.display import Readout

    return Readout(
        phi_deg=info["phi_deg"],
        theta_deg=info["theta_deg"],
        psi_deg=info["psi_deg"] % 360.0,
        cas_kt=info["cas_kt"],
        altitude_ft=info["altitude_ft"],
        vertical_speed_fpm=info["vertical_speed_fpm"],
        rotor_rpm=info["rotor_rpm"],
        nacelle_deg=info["nacelle_deg"],
        nacelle_target_deg=info["nacelle_target_deg"],
        flap_deg=info["flap_deg"],
        gear=info["gear"],
        scas_on=info["scas_on"] > 0.5,
        corridor_kt=(info["corridor_low_kt"], info["corridor_high_kt"]),
        time_s=info["time_s"],
        frame_ms=frame_ms,
        message=message,
        # A log of an older version has no torque column.
        torque_pct=info.get("torque_pct"),
    )


def visual_from(info: dict, flap_max_deg: float):
    """The FlightGear packet's :class:`~xv15gym.pilot.flightgear.VisualState` of a step's
    ``info`` (or a log row): SI and radians."""
    from xv15gym.model import units as U
    from xv15gym.pilot.flightgear import VisualState

    d = math.radians
    return VisualState(
        north_m=info["north_m"],
        east_m=info["east_m"],
        height_agl_m=info["height_agl_m"],
        phi=d(info["phi_deg"]),
        theta=d(info["theta_deg"]),
        psi=d(info["psi_deg"]),
        alpha=d(info["alpha_deg"]),
        beta=d(info["beta_deg"]),
        phidot=d(info["phi_dot_deg_s"]),
        thetadot=d(info["theta_dot_deg_s"]),
        psidot=d(info["psi_dot_deg_s"]),
        cas_mps=info["cas_kt"] * U.KT,
        v_north=info["v_north_m_s"],
        v_east=info["v_east_m_s"],
        v_down=info["v_down_m_s"],
        u=info["u_m_s"],
        v=info["v_m_s"],
        w=info["w_m_s"],
        ax=info["ax_m_s2"],
        ay=info["ay_m_s2"],
        az=info["az_m_s2"],
        rotor_rpm=info["rotor_rpm"],
        rotor_azimuth=d(info["rotor_azimuth_deg"]),
        nacelle=d(info["nacelle_deg"]),
        flap=info["flap_deg"] / flap_max_deg,
        gear=info["gear"],
        wow=info["weight_on_wheels"] > 0.5,
        elevator=info["elevator"],
        aileron=info["aileron"],
        rudder=info["rudder"],
    )


def _process_age_s() -> float:
    """Seconds since this process started (Linux: /proc; elsewhere 0)."""
    try:
        with open("/proc/self/stat") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            uptime = float(fh.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


class Pacer:
    """Paces frames against the wall clock (``realtime``) or runs them back to back."""

    def __init__(self, rate_hz: float, realtime: bool = True):
        self.period_ns = int(round(1e9 / rate_hz))
        self.realtime = realtime
        self.deadline = time.perf_counter_ns() + self.period_ns

    def wait(self, now_ns: int, overran: bool) -> None:
        """Wait for the next frame's start; after an overrun start it at once (lost time
        dropped)."""
        if overran or not self.realtime:
            self.deadline = now_ns + self.period_ns
            return
        remaining = (self.deadline - now_ns) / 1e9
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)
        while time.perf_counter_ns() < self.deadline:
            pass
        self.deadline += self.period_ns


class Session:
    """One piloted session: the env, the cockpit, the display, FlightGear and the log."""

    def __init__(self, opts: PlayOptions, notify=None):
        import gymnasium as gym

        import xv15gym  # noqa: F401 - registers the envs

        self.t_created = time.perf_counter()
        self.process_age_s = _process_age_s()
        self.opts = opts
        self.notify = notify or (lambda m: print(m, file=sys.stderr, flush=True))
        kw = dict(
            frame_hz=opts.rate_hz,
            scas=opts.scas,
            wind_kt=opts.wind_kt,
            turbulence=opts.turbulence,
            **opts.env_kwargs,
        )
        from xv15gym.envs.make import TASK_KWARGS

        names = list(kw.get("starts", TASK_KWARGS[ENV_ID]["starts"]))
        if opts.start not in names:
            # Any trim library entry is a start too: the env is made with it among its starts
            # (once: each make traces the model).
            kw["starts"] = [*names, opts.start]
        self.env = gym.make(ENV_ID, **kw)
        self.core = self.env.unwrapped
        self.flap_settings_deg = [
            math.degrees(v) for v in np.asarray(self.core.params.aircraft.flap_settings)
        ]
        self.pilot = None
        self.inputs = None
        if opts.autopilot:
            from xv15gym.pilot.autopilot import make_autopilot

            self.pilot = make_autopilot(opts.autopilot, self.core)
        self.window = None
        self.pg = None
        if not opts.headless or not opts.autopilot:
            self._init_pygame()
        self.fg = opts.fg_output
        if self.fg is None and opts.flightgear:
            from xv15gym.pilot.flightgear import FlightGearOutput, parse_address

            host, port = parse_address(opts.flightgear, 5550, "--flightgear")
            generic = opts.fg_generic or f"{host}:{port + 1}"
            gen = parse_address(generic, port + 1, "--flightgear-generic")
            self.fg = FlightGearOutput((host, port), opts.fg_version, gen, opts.airport)
        self.log = FlightLog(opts.log) if opts.log else None
        self.stats = FrameStats(opts.rate_hz)
        self.info: dict | None = None
        self.message = ""
        self.ended = ""
        self.paused = False
        self.frame_ms: float | None = None
        self.logged_time: float | None = None

    # -- set-up --------------------------------------------------------------------------------
    def _init_pygame(self) -> None:
        from xv15gym.display import _pygame

        if self.opts.headless:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        # Joystick events without a focused window (headless, or the window in the back).
        os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
        pg = _pygame()
        self.pg = pg
        # The event queue needs the video subsystem (SDL's dummy driver when headless); the
        # other pygame modules (audio among them) are not wanted.
        pg.display.init()
        pg.joystick.init()
        if not self.opts.headless:
            from xv15gym.display import Window

            self.window = Window(self.opts.window_size, title="xv15 play")
        if not self.opts.autopilot:
            from xv15gym.pilot.inputs import PilotInput, load_bindings

            self.inputs = PilotInput(
                load_bindings(self.opts.bindings),
                flap_settings_deg=self.flap_settings_deg,
                keyboard=self.window is not None,
                notify=self.notify,
            )

    def reset(self) -> None:
        """A new episode at the chosen start; the cockpit set to its controls."""
        obs, info = self.env.reset(seed=self.opts.seed, options={"start": self.opts.start})
        self.info = None
        self.ended = ""
        self.paused = False
        if self.pilot is not None:
            self.pilot.reset()
        if self.inputs is not None:
            from xv15gym.pilot.inputs import Cockpit

            t = self.core.trim_controls()
            flaps = np.asarray(self.flap_settings_deg)
            self.inputs.start(
                Cockpit(
                    long_stick=t["long_stick"],
                    lat_stick=t["lat_stick"],
                    pedal=t["pedal"],
                    lever=t["collective"],
                    nacelle_switch=0.0,
                    flap_index=int(np.argmin(np.abs(flaps - math.degrees(t["flap"])))),
                    gear=t["gear"],
                    brake=t["brake"],
                    scas=t["scas"],
                )
            )

    # -- the loop ------------------------------------------------------------------------------
    def frame(self) -> bool:
        """One frame's work (no pacing): events, the cockpit's action, the step, the display,
        FlightGear and the log. Returns False when the session should end (quit, or a scripted
        flight's end). Each part's time goes into the statistics (``FrameStats.parts``)."""
        clock = time.perf_counter_ns
        t0 = clock()
        events = self.pg.event.get() if self.pg is not None else []
        if self.pg is not None and any(e.type == self.pg.QUIT for e in events):
            return False
        if self.inputs is not None:
            cmd = self.inputs.update(events, 1.0 / self.opts.rate_hz)
            if cmd.quit:
                return False
            if cmd.next_start:
                names = self.core.start_names
                self.opts.start = names[(names.index(self.opts.start) + 1) % len(names)]
                self.notify(f"xv15 play: start {self.opts.start}")
                self.reset()
            elif cmd.reset:
                self.reset()
            if cmd.pause:
                self.paused = not self.paused
            for side in ("left", "right"):
                if getattr(cmd, f"fail_{side}_engine") and self.info is not None:
                    self.env.unwrapped.fail_engine(side)
                    self.notify(f"xv15 play: {side} engine failed")
        t1 = t2 = clock()
        if not self.paused and not self.ended:
            a = self.inputs.action() if self.pilot is None else self.pilot.action(self.info)
            t1 = clock()
            _, _, term, trunc, info = self.env.step(a)
            self.info = info
            t2 = clock()
            if self.pilot is not None:
                self.pilot.prefetch(info)
            if term or trunc:
                self.ended = info["reason"] if term else "time limit"
        elif self.paused:
            self.stats.paused_frames += 1
        info = self.info
        t3 = t4 = t5 = clock()
        if info is not None:
            self.message = self._message(self.paused)
            if self.window is not None:
                self.window.present(readout_from(info, self.frame_ms, self.message))
            t4 = clock()
            if self.fg is not None:
                self.fg.send(visual_from(info, self.flap_settings_deg[-1]))
            t5 = clock()
            if self.log is not None and not self.paused and self.logged_time != info["time_s"]:
                self.log.write(info)
                self.logged_time = info["time_s"]
        t6 = clock()
        self.stats.part(input=t1 - t0, step=t2 - t1, display=t4 - t3, flightgear=t5 - t4)
        self.stats.part(pilot_and_log=(t3 - t2) + (t6 - t5))
        # A scripted flight ends with its episode; a person's waits for a reset.
        return not (self.ended and self.pilot is not None)

    def run(self) -> dict:
        """Fly until quit, the duration, or (scripted) the end of the flight, paced to the
        wall clock; returns the session's summary (the statistics among it)."""
        opts = self.opts
        self.reset()
        n_max = self._frames_max()
        pacer = None
        first_frame_s = None
        ok = True
        # The objects made so far (JAX's, the env's: hundreds of thousands) out of the garbage
        # collector's full passes, which would otherwise stop a frame for milliseconds.
        gc.collect()
        gc.freeze()
        try:
            while n_max is None or len(self.stats.compute) < n_max:
                t0 = time.perf_counter_ns()
                go_on = self.frame()
                t1 = time.perf_counter_ns()
                if pacer is None:
                    # The first frame: its step compiled (or loaded from the cache) the env's
                    # programs; it is not one of the statistics' frames.
                    first_frame_s = time.perf_counter() - self.t_created
                    pacer = Pacer(opts.rate_hz, opts.realtime)
                    over = False
                else:
                    over = self.stats.frame(t0, t1, pacer.deadline)
                self.frame_ms = (t1 - t0) / 1e6
                if not go_on:
                    break
                pacer.wait(time.perf_counter_ns(), over)
        except KeyboardInterrupt:
            self.notify("xv15 play: interrupted, ending the session")
        except BaseException:
            ok = False
            raise
        finally:
            self.close(ok)
        return self.summary(first_frame_s)

    def _frames_max(self) -> int | None:
        """The session's frames by ``duration_s`` (None: until quit)."""
        d = self.opts.duration_s
        return None if d is None else int(round(d * self.opts.rate_hz))

    def _duration_reached(self) -> bool:
        n_max = self._frames_max()
        return n_max is not None and len(self.stats.compute) >= n_max

    def summary(self, first_frame_s: float | None = None) -> dict:
        """The session's statistics and outcome (``run``'s result)."""
        opts = self.opts
        summary = self.stats.summary()
        summary.update(
            start=opts.start,
            autopilot=opts.autopilot,
            sim_time_s=None if self.info is None else self.info["time_s"],
            ended=self.ended or ("duration" if self._duration_reached() else "quit"),
            start_to_first_frame_s=first_frame_s,
            process_to_first_frame_s=(
                None if first_frame_s is None else first_frame_s + self.process_age_s
            ),
            paused_frames=self.stats.paused_frames,
        )
        if self.pilot is not None:
            summary["autopilot_phase"] = self.pilot.phase_label
        if self.fg is not None:
            summary.update(flightgear_packets=self.fg.sent, flightgear_send_errors=self.fg.errors)
        if self.log is not None:
            summary.update(log=str(self.log.path), log_rows=self.log.rows)
        return summary

    def _message(self, paused: bool) -> str:
        parts = []
        if self.ended:
            parts.append(f"{self.ended.upper()}: R to reset" if self.inputs else self.ended)
        if paused:
            parts.append("PAUSED")
        if self.inputs is not None and self.inputs.warning:
            parts.append(self.inputs.warning)
        if self.info is not None:
            if self.info["stall_warning"] > 0.5:
                parts.append("STALL")
            if self.info["envelope_exceeded"] > 0.5:
                parts.append("ENVELOPE")
            # Failed by the instructor or by the env's keywords.
            parts += [
                f"{side.upper()} ENGINE OUT"
                for side in ("left", "right")
                if self.info[f"engine_failed_{side}"] > 0.5
            ]
        return " | ".join(parts)

    def close(self, ok: bool = True) -> None:
        if self.log is not None:
            self.log.close(ok)
        if self.fg is not None:
            self.fg.close()
        if self.window is not None:
            self.window.close()
            self.window = None
        self.env.close()
