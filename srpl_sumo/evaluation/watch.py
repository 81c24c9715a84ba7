"""`srpl-sumo watch`: one episode of a policy in sumo-gui, the ego highlighted and the camera on it.

The env runs unchanged on a `sim.gui.GuiSession` instead of libsumo (same SUMO arguments and seed, so
the same episode an evaluation runs); what SUMO does not drive is drawn as GUI polygons in the
colours of the env's bird's-eye frames (`env.render.COLOURS`).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

NO_DISPLAY = ("srpl-sumo watch: no display (DISPLAY is not set), so sumo-gui cannot open; record the episode "
              "instead: srpl-sumo evaluate --policy ... --scenarios FILE --video DIR --out FILE.csv")
ZOOM = 600.0
"""sumo-gui zoom (percent) of the camera on the ego: about 60 m across a 1000 px window."""


def watch(policy: Any, scenario: str | os.PathLike, traffic: str = "reactive", seed: int = 0,
          cache_root: str | os.PathLike = "sumo_nets", delay_ms: float = 100.0, max_steps: int | None = None,
          screenshot: str | os.PathLike | None = None, quit_on_end: bool = False,
          config: Any = None) -> dict[str, Any]:
    """Drive `scenario` once with `policy` ("expert", "random" or an object with `act`) in sumo-gui.

    Returns the episode's metrics (`info["episode_summary"]`, or the running totals when `max_steps` cut it)
    and, with `screenshot`, the path of the GUI view saved at the end.
    """
    from ..env.driving_env import DrivingConfig, ScenarioDrivingEnv
    from ..sim.gui import GuiSession
    from .episodes import policy_action

    config = config or DrivingConfig()  # `config`: the task profile's (`srpl-sumo watch --task`)
    if policy == "expert":
        config = dataclasses.replace(config, ego_control="log_replay")
    env = ScenarioDrivingEnv(scenarios=[scenario], traffic=traffic, sampling="sequential", config=config,
                             cache_root=cache_root)
    gui = GuiSession(env.config.sumo, delay_ms=delay_ms, quit_on_end=quit_on_end)
    env.session = gui  # the env's every SUMO call now goes to sumo-gui
    painter = _Painter(env, gui)
    gui.pre_step = painter.paint
    rng = np.random.default_rng(seed)
    result: dict[str, Any] = {}
    try:
        obs, info = env.reset(seed=seed, options={"scenario_index": 0})
        if not gui.started:  # replay traffic: the env needs no SUMO, the GUI still shows the road
            prep = env.prep
            gui.load(prep.converted.net_file, [], seed, scenario=prep.scenario.scenario_id)
            gui.step()
        steps, done = 0, False
        while not done and (max_steps is None or steps < max_steps):
            obs, reward, terminated, truncated, info = env.step(policy_action(policy, obs, rng))
            if env.traffic_mode != "reactive":
                gui.step()
            steps += 1
            done = terminated or truncated
        result = dict(info.get("episode_summary") or {**env.render_state()["episode"], "route_completion":
                                               env.route_completion, "scenario_id": env.prep.scenario.scenario_id})
        if screenshot is not None:
            result["screenshot"] = str(gui.screenshot(screenshot))
    finally:
        gui.close()
    return result


class _Painter:
    """Before each GUI step: boxes of what SUMO does not drive, the ego highlighted, the camera on it."""

    def __init__(self, env: Any, gui: Any) -> None:
        from ..sim.gui import GuiBoxes

        self.env, self.gui = env, gui
        self.boxes = GuiBoxes(gui)
        self.coloured: set[str] = set()
        self.categories: np.ndarray | None = None
        self.prep = None
        self.zoomed = False

    def paint(self) -> None:
        from ..env.render import CAT_EGO, CAT_REACTIVE, COLOURS, _row_categories
        from ..sim.geometry import box_corners
        from ..sim.traffic import EGO_VEHICLE_ID

        env, sumo = self.env, self.gui.sumo
        prep = env.prep
        if prep is not self.prep:
            self.prep, self.categories = prep, _row_categories(prep)
        # SUMO time t (before this step) -> the step ends at log step first_step + t / dt
        log_step = prep.first_step + int(round(self.gui.time_s / env.config.sumo.step_length_s))
        objects, rows = prep.objects, env.traffic.replay_rows
        rows = rows[objects.valid[rows, log_step]] if log_step < objects.num_steps and len(rows) else rows[:0]
        boxes = {f"obj.{objects.ids[r]}": (objects.corners[r, log_step], tuple(COLOURS[self.categories[r]]))
                 for r in rows}
        s, p = env.ego.state, prep.ego_params
        boxes["ego"] = (box_corners(s.x, s.y, s.heading, p.length_m, p.width_m)[0], tuple(COLOURS[CAT_EGO]))
        self.boxes.update(boxes)
        for vid in sumo.vehicle.getIDList():
            if vid in self.coloured:
                continue
            self.coloured.add(vid)
            if vid == EGO_VEHICLE_ID:
                sumo.vehicle.setColor(vid, (*map(int, COLOURS[CAT_EGO]), 255))
                sumo.vehicle.highlight(vid, (255, 255, 0, 255))
            else:
                sumo.vehicle.setColor(vid, (*map(int, COLOURS[CAT_REACTIVE]), 255))
        if not self.zoomed:
            try:
                sumo.gui.setSchema("View #0", "real world")  # car shapes, grey roads
            except Exception:  # noqa: BLE001 - a SUMO without that scheme keeps its default
                pass
            sumo.gui.setZoom("View #0", ZOOM)
            self.zoomed = True
        sumo.gui.setOffset("View #0", float(s.x), float(s.y))


def load_watch_policy(name: str) -> Any:
    """`expert`, `random`, or a checkpoint loaded with `algos.load_policy` (ValueError with one line otherwise)."""
    if name in ("expert", "random"):
        return name
    path = Path(name)
    if not path.exists():
        raise ValueError(f"{path}: --policy: no such checkpoint (or use expert / random)")
    from ..algos import load_policy

    try:
        return load_policy(path)
    except (OSError, ValueError, KeyError, RuntimeError) as e:
        raise ValueError(f"{path}: --policy: cannot load checkpoint: {e}") from None
