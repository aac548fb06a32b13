# %% [markdown]
# # The seed paper's Figs. 10-13 with xv15gym: SCAS/SAS step responses and the complete flight
#
# **Fig. 10** - response to a longitudinal stick step in hover (nacelle 90 deg, zero airspeed):
# with the SCAS the pitch attitude follows its command at the command model's limited rate and
# settles; with the SAS only (rate dampers and washed-out attitude retention) the response is
# damped and stays bounded but the attitude is not held at a command (it rises to two to four
# times the SCAS's change, then drifts back as the retention washes out); without augmentation
# the hover's unstable mid-term oscillation grows.
#
# **Figs. 11-13** - the complete flight (`xv15 demo`): vertical take-off, hover, conversion
# through the nacelle detents, airplane-mode flight, reconversion and landing near the start,
# flown by the scripted pilot through the cockpit controls; 3-D trajectory, attitudes, and the
# pilot's longitudinal stick activity with the SCAS against the SAS only.
#
# Executed with `python notebooks/build.py` (about 6 minutes on 2 cores).

# %%

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from xv15gym import demo
from xv15gym.model.fcc import fcc_initial, load_fcc
from xv15gym.model.params import load_params
from xv15gym.model.pytree import replace
from xv15gym.model.trim_library import start
from xv15gym.model.types import calm_environment
from xv15gym.simulate import fly

# The sea-level hover of the shipped trim library, with the ground 150 m below.
fp = load_fcc()
pf = replace(load_params(dtype=jnp.float32), fcc=fp)
_, x0, c0 = start("hover_n90_0kt_0ft_13000lb", pf)
ENV = replace(calm_environment(), ground_altitude=jnp.float32(-150.0))
N, DT = 750, 0.02
t = np.arange(N) * DT
runner = jax.jit(fly)


def step_response(sas, scas, d_long=-0.1, t_step=1.0):
    f = jnp.float32
    c = replace(c0, sas=f(sas), scas=f(scas), nacelle_switch=f(0.0))
    x = replace(x0, fcc=fcc_initial(fp, x0, c))
    sched = jax.tree_util.tree_map(lambda a: jnp.full((N,), a, f), c)
    stick = float(c0.long_stick) + d_long * (t >= t_step)
    sched = replace(sched, long_stick=jnp.asarray(stick, f))
    _, logs = runner(pf, x, sched, ENV, jax.random.PRNGKey(0))
    return {k: np.asarray(v) for k, v in logs.items()}


runs = {
    "SCAS (attitude command)": step_response(1.0, 1.0),
    "SAS only (rate dampers, attitude retention)": step_response(1.0, 0.0),
    "no augmentation": step_response(0.0, 0.0),
}
fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
for lab, lg in runs.items():
    ax[0].plot(t, lg["theta_deg"], label=lab)
    ax[1].plot(t, lg["q_deg_s"], label=lab)
theta_cmd = runs["SCAS (attitude command)"]["theta_deg"][49] + 2.0  # 0.1 stick x 20 deg
ax[0].axhline(theta_cmd, color="k", ls=":", label="commanded attitude (SCAS)")
ax[0].set_ylabel("pitch attitude (deg)")
ax[0].set_ylim(-10, 20)
ax[1].set_ylabel("pitch rate (deg/s)")
ax[1].set_ylim(-15, 15)
ax[1].set_xlabel("time (s)")
ax[0].legend()
ax[0].set_title("Fig. 10: 0.1 aft longitudinal stick step at 1 s, hover (nacelle 90 deg)")
for a in ax:
    a.grid(True, alpha=0.3)
fig.tight_layout()
for lab, lg in runs.items():
    th = lg["theta_deg"]
    print(
        f"{lab:44s} pitch change at 3 / 6 / 15 s: "
        f"{th[150] - th[49]:6.2f} {th[300] - th[49]:6.2f} {th[-1] - th[49]:6.2f} deg"
    )

# %% [markdown]
# ## Figs. 11-13: the complete flight, SCAS on and SAS only

# %%
scas_logs, prep = demo.run_flight(demo.Mission(scas=True))
sas_logs, _ = demo.run_flight(demo.Mission(scas=False), prepared=demo._with_scas(prep, False))
env = demo.load_envelope()
for lab, lg in (("SCAS on", scas_logs), ("SAS only", sas_logs)):
    s = demo.summarise(lg, demo.Mission(scas=lab == "SCAS on"), demo.check_envelope(lg, env))
    print(
        lab,
        {
            k: s[k]
            for k in ("completed", "landing_distance_from_start_m", "max_altitude_ft", "max_cas_kt")
        },
    )
    print("   nacelle history", [(h["time_s"], h["nacelle_deg"]) for h in s["nacelle_history"]])
    print("   envelope", s["envelope_exceedances"] or "no exceedance")
    print("   long. stick activity", {k: round(v, 2) for k, v in s["long_stick_activity"].items()})

# %%
fig = plt.figure(figsize=(9, 7))
ax = fig.add_subplot(projection="3d")
for lab, lg in (("SCAS on", scas_logs), ("SAS only", sas_logs)):
    ax.plot(lg["east_m"], lg["north_m"], lg["altitude_ft"], lw=1, label=lab)
ax.scatter([0], [0], [0], marker="^", c="k", s=50, label="start")
ax.set_xlabel("east (m)")
ax.set_ylabel("north (m)")
ax.set_zlabel("altitude (ft)")
ax.legend()
ax.set_title("Fig. 11: trajectory of the complete flight")

# %%
fig, axs = plt.subplots(5, 1, figsize=(10, 12), sharex=True)
for key, lab, a in zip(
    ["nacelle_deg", "cas_kt", "theta_deg", "phi_deg", "altitude_ft"],
    ["nacelle (deg)", "CAS (kt)", "pitch (deg)", "roll (deg)", "altitude (ft)"],
    axs,
    strict=True,
):
    a.plot(scas_logs["time_s"], scas_logs[key], lw=1, label="SCAS on")
    a.plot(sas_logs["time_s"], sas_logs[key], lw=1, label="SAS only")
    a.set_ylabel(lab)
    a.grid(True, alpha=0.3)
axs[0].legend()
axs[-1].set_xlabel("time (s)")
axs[0].set_title("Fig. 12: attitudes, airspeed and nacelle angle through the flight")
fig.tight_layout()

# %%
fig, ax = plt.subplots(figsize=(10, 4))
ax.plot(scas_logs["time_s"], scas_logs["long_stick_in"], lw=1, label="SCAS on")
ax.plot(sas_logs["time_s"], sas_logs["long_stick_in"], lw=1, label="SAS only")
ax.set_xlabel("time (s)")
ax.set_ylabel("longitudinal stick from full aft (in)")
ax.set_title("Fig. 13: pilot's longitudinal stick activity")
ax.legend()
ax.grid(True, alpha=0.3)
