# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python (armlib)
#     language: python
#     name: armlib
# ---

# %% [markdown]
# # Explorer: change the set-up, watch the two filters answer
#
# Two methods run side by side on the same seed: the same truth, the same measurements and
# the same first guess (common random numbers), so their difference is the methods' alone.
# Each change of a control runs both again (`armlib.pipeline.explorer`) and redraws the
# estimates of $\omega_1, \omega_2$ against the truth and their errors with the $\pm 2$
# spread band. The readout gives each method's RMSE over every step and after
# `params/study.yaml`'s burn-in, their paired difference on this seed, the filter times and
# where the set-up lies on the report's study maps. A bad value shows its one-line message
# and keeps the last good figure. `make explore` serves this page; it writes nothing.

# %% tags=["parameters"]
# Parameters (every other number comes from params_dir)
params_dir = None          # None: the checkout's params/
study_dir = None           # None: reports/study (the study's results, if make report ran)
debounce = 0.15            # s: changes arriving within this time make one update

# %%
import asyncio
from pathlib import Path

import ipywidgets as w
from IPython.display import display

from armlib.methods import METHODS
from armlib.pipeline import explorer, params, paths

setup = params.load(params_dir)
try:
    points = explorer.load_study(Path(study_dir) if study_dir else paths.REPORTS / "study")
except Exception as err:  # noqa: BLE001 - a broken study folder: the explorer still runs
    points = None
    print(f"study results not read ({type(err).__name__}): run make report")
view = explorer.View(setup, points)
start = explorer.defaults(setup)
slider = {"continuous_update": False, "style": {"description_width": "150px"},
          "layout": w.Layout(width="420px")}
controls = {
    "scenario": w.ToggleButtons(options=params.SCENARIOS, value=start.scenario,
                                description="scenario", style={"description_width": "150px"}),
    "method_a": w.Dropdown(options=list(METHODS), value=start.method_a, description="method A",
                           **slider),
    "method_b": w.Dropdown(options=list(METHODS), value=start.method_b,
                           description="method B (vs A)", **slider),
    "ensemble_size": w.IntText(value=start.ensemble_size, description="N (members)", **slider),
    "r_sd": w.FloatLogSlider(value=start.r_sd, base=10, min=-4, max=-1, step=0.05,
                             readout_format=".2g", description="measurement sd (rad)",
                             **slider),
    "q_sd": w.FloatLogSlider(value=start.q_sd, base=10, min=-5, max=-1, step=0.05,
                             readout_format=".2g", description="ω process sd (rad/s)",
                             **slider),
    "guess_omega_sd": w.FloatSlider(value=start.guess_omega_sd, min=0.0, max=5.0, step=0.05,
                                    description="ω first-guess sd (rad/s)", **slider),
    "dt": w.FloatSlider(value=start.dt, min=0.001, max=0.05, step=0.001, readout_format=".3f",
                        description="dt (s)", **slider),
    "duration": w.FloatSlider(value=start.duration, min=0.5, max=30.0, step=0.5,
                              description="duration (s)", **slider),
    "seed": w.IntSlider(value=start.seed, min=0, max=999, description="seed", **slider),
}
message = w.HTML(explorer.message_html(""))
readout = w.HTML()
image = w.Image(format="png", layout=w.Layout(width="800px"))
pending = explorer.Pending()


def current() -> explorer.Controls:
    """The controls' values now."""
    return explorer.Controls(**{k: c.value for k, c in controls.items()})


def run_pending() -> None:
    """One update with the latest values (none if they were taken already)."""
    c = pending.take()
    if c is None:
        return
    if view.update(c):
        image.value = view.png
        readout.value = view.readout
    message.value = explorer.message_html(view.message)


def changed(_change) -> None:
    """A control changed: coalesce changes over ``debounce`` s into one update."""
    if pending.submit(current()) and debounce > 0:
        asyncio.get_event_loop().call_later(debounce, run_pending)
    elif debounce <= 0:
        run_pending()


for c in controls.values():
    c.observe(changed, names="value")
pending.submit(current())
run_pending()
display(w.HBox([w.VBox(list(controls.values())), w.VBox([message, readout])]), image)
