"""Bird's-eye frames of an episode, rasterised with numpy and Pillow (no matplotlib per frame).

The static layer (drivable area, lane centre lines, road lines and edges, crosswalks, the reference
path) is drawn once per scenario into a world-aligned image; a frame is a crop of it around the ego
with the moving parts drawn on top: object boxes coloured by kind, the ego, optional lidar beams,
the next waypoints and a text overlay (step, speed, reward, cost, route completion, and the S2C
distribution when the evaluation hands one in through `env.render_extras["s2c"]`). North is up.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..scenario.model import ObjectType
from ..sim.geometry import box_corners, boxes_overlap

CAT_EGO, CAT_REACTIVE, CAT_REPLAYED, CAT_PARKED, CAT_PEDESTRIAN, CAT_CYCLIST, CAT_OBJECT = range(7)
CATEGORY_NAMES = ("ego", "reactive", "replayed", "parked", "pedestrian", "cyclist", "object")
COLOURS = np.array([
    (235, 64, 52),    # ego: red
    (66, 135, 245),   # reactive (SUMO-driven) vehicle: blue
    (64, 200, 215),   # replayed vehicle: cyan
    (150, 150, 160),  # parked vehicle: grey
    (80, 215, 80),    # pedestrian: green
    (245, 200, 40),   # cyclist: yellow
    (190, 125, 75),   # static object: brown
], dtype=np.uint8)
BACKGROUND = (28, 30, 34)
ROAD = (72, 75, 82)
LANE_LINE = (118, 122, 130)
ROAD_LINE = (170, 150, 70)
ROAD_EDGE = (210, 210, 215)
CROSSWALK = (98, 100, 108)
REFERENCE = (235, 235, 235)
WAYPOINT = (255, 255, 255)
LIDAR_HIT = (255, 120, 110)
LIDAR_FREE = (95, 60, 60)
CRASH_OUTLINE = (255, 0, 255)
MAX_STATIC_PX = 4096
"""Largest side of the static layer; beyond it the layer is drawn coarser and crops are scaled up."""
STATIC_MARGIN_M = 150.0
"""The static layer covers the ego's logged path plus this margin beyond the view (the ego stays near its route)."""


@dataclass(frozen=True)
class RenderConfig:
    """Frame size and content; `ScenarioDrivingEnv(render_config=...)`."""

    size_px: int = 400
    """Frame height and width."""
    metres_per_px: float = 0.2
    """Scale: 400 px x 0.2 m = an 80 m square around the ego."""
    lidar: bool = False
    """Draw the lidar beams (hits bright, free beams dim)."""
    overlay: bool = True
    """Text overlay, legend and S2C bars."""

    def __post_init__(self) -> None:
        if not 32 <= int(self.size_px) <= 4096:
            raise ValueError(f"render_config.size_px: must be in 32..4096, got {self.size_px}")
        if not self.metres_per_px > 0:
            raise ValueError(f"render_config.metres_per_px: must be > 0, got {self.metres_per_px}")


class StaticLayer:
    """The scenario's map rasterised once, world-aligned: pixel (u, v) = ((x - x0) k, (y1 - y) k)."""

    def __init__(self, prep: Any, config: RenderConfig) -> None:
        half_m = 0.5 * config.size_px * config.metres_per_px * math.sqrt(2.0)
        log = np.asarray(prep.ego_log)[:, :2]
        lo = log.min(axis=0) - half_m - STATIC_MARGIN_M
        hi = log.max(axis=0) + half_m + STATIC_MARGIN_M
        k = 1.0 / config.metres_per_px
        side = float(max(hi - lo) * k)
        self.scale = min(1.0, MAX_STATIC_PX / side)
        self.k = k * self.scale
        self.x0, self.y1 = float(lo[0]), float(hi[1])
        w, h = (int(math.ceil((hi - lo)[i] * self.k)) + 1 for i in (0, 1))
        img = Image.new("RGB", (w, h), BACKGROUND)
        draw = ImageDraw.Draw(img)
        self._draw_map(draw, prep)
        self.image = np.asarray(img)
        self.categories = _row_categories(prep)

    def px(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        out = np.empty_like(xy)
        out[..., 0] = (xy[..., 0] - self.x0) * self.k
        out[..., 1] = (self.y1 - xy[..., 1]) * self.k
        return out

    def _line(self, draw: ImageDraw.ImageDraw, pts: np.ndarray, fill: tuple, width: int) -> None:
        if len(pts) >= 2:
            draw.line([tuple(p) for p in self.px(pts)], fill=fill, width=width)

    def _draw_map(self, draw: ImageDraw.ImageDraw, prep: Any) -> None:
        import shapely

        area = getattr(getattr(prep.converted, "drivable", None), "polygon", None)
        if area is not None:
            for poly in shapely.get_parts(area):
                if poly.geom_type != "Polygon" or poly.is_empty:
                    continue
                draw.polygon([tuple(p) for p in self.px(np.asarray(poly.exterior.coords))], fill=ROAD)
                for ring in poly.interiors:
                    draw.polygon([tuple(p) for p in self.px(np.asarray(ring.coords))], fill=BACKGROUND)
        m = prep.scenario.map
        width = max(1, int(round(0.15 * self.k)))
        for cw in m.crosswalks:
            if len(cw.points) >= 3:
                draw.polygon([tuple(p) for p in self.px(cw.points)], outline=CROSSWALK, width=width)
        for lane in m.lanes:
            self._line(draw, lane.centerline, LANE_LINE, 1)
        for line in m.road_lines:
            self._line(draw, line.points, ROAD_LINE, 1)
        for edge in m.road_edges:
            self._line(draw, edge.points, ROAD_EDGE, width)
        self._line(draw, prep.reference.xy, REFERENCE, width)


def _row_categories(prep: Any) -> np.ndarray:
    """Per LoggedObjects row, how a replayed object of it is drawn (vehicles parked or moving, people, objects)."""
    by_id = {t.id: t for t in prep.scenario.tracks}
    parked = {str(getattr(p, "track_id", "")) for p in getattr(prep.converted, "plans", ())
              if getattr(p, "kind", "") == "parked"}
    kind_cat = {ObjectType.VEHICLE: CAT_REPLAYED, ObjectType.PEDESTRIAN: CAT_PEDESTRIAN,
                ObjectType.CYCLIST: CAT_CYCLIST, ObjectType.OTHER: CAT_OBJECT}
    out = np.empty(len(prep.objects.ids), dtype=np.int64)
    for i, tid in enumerate(prep.objects.ids):
        cat = kind_cat.get(by_id[tid].object_type, CAT_OBJECT)
        out[i] = CAT_PARKED if cat == CAT_REPLAYED and tid in parked else cat
    return out


def scene_objects(state: Mapping[str, Any], categories: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners (N, 4, 2) and drawing categories (N,) of every object present at the state's step.

    The traffic's frame is read again (its replayed rows come first, SUMO-driven vehicles after them);
    once SUMO is gone (an episode ended by a simulation error), every object is shown from its log.
    """
    prep, traffic, step = state["prep"], state["traffic"], int(state["log_step"])
    objects = prep.objects
    if state.get("sumo_running", False) or traffic.sumo is None:
        try:
            frame = traffic.frame(step)
            rows = traffic.replay_rows
            if step < objects.num_steps and len(rows):
                rows = rows[objects.valid[rows, step]]
            else:
                rows = rows[:0]
            n_reactive = len(frame.corners) - len(rows)
            if n_reactive >= 0:
                cats = np.concatenate([categories[rows], np.full(n_reactive, CAT_REACTIVE, np.int64)])
                return frame.corners, cats
        except Exception:  # noqa: BLE001 - a SUMO that failed mid-step; fall back to the log below
            pass
    rows = objects.all_rows
    frame = objects.frame(step, rows)
    rows = rows[objects.valid[rows, step]] if step < objects.num_steps and len(rows) else rows[:0]
    return frame.corners, categories[rows]


class FrameRenderer:
    """Frames (H, W, 3) uint8 of an env's state; one static layer per scenario, cached."""

    def __init__(self, config: RenderConfig | None = None) -> None:
        self.config = config or RenderConfig()
        self._layers: dict[int, tuple[Any, StaticLayer]] = {}
        self._font = _font(12)
        self._legend = _legend(self._font) if self.config.overlay else None
        self._last: tuple[int, int, float, float] | None = None  # (prep id, step, reward, cost)

    def layer(self, prep: Any) -> StaticLayer:
        hit = self._layers.get(id(prep))
        if hit is None or hit[0] is not prep:
            if len(self._layers) >= 8:
                self._layers.pop(next(iter(self._layers)))
            hit = (prep, StaticLayer(prep, self.config))
            self._layers[id(prep)] = hit
        return hit[1]

    def blank(self) -> np.ndarray:
        return _background(self.config.size_px).copy()

    def render(self, state: Mapping[str, Any] | None) -> np.ndarray:
        """The frame of `state` (`ScenarioDrivingEnv.render_state()`); a blank frame before the first reset."""
        if state is None:
            return self.blank()
        cfg, prep, ego = self.config, state["prep"], state["ego"]
        layer = self.layer(prep)
        n = cfg.size_px
        src = int(math.ceil(n * layer.scale))  # static pixels covered by the frame
        cu, cv = layer.px(np.array([ego.x, ego.y]))
        u0, v0 = int(round(cu)) - src // 2, int(round(cv)) - src // 2
        crop = _crop(layer.image, u0, v0, src)
        img = Image.fromarray(crop)
        if src != n:
            img = img.resize((n, n), Image.NEAREST)
        f = n / src  # static pixels -> frame pixels

        def to_frame(xy: np.ndarray) -> np.ndarray:
            return (layer.px(xy) - (u0, v0)) * f

        draw = ImageDraw.Draw(img)
        corners, cats = scene_objects(state, layer.categories)
        p = prep.ego_params
        ego_box = box_corners(ego.x, ego.y, ego.heading, p.length_m, p.width_m)[0]
        hit = boxes_overlap(ego_box, corners) if len(corners) else np.zeros(0, bool)
        if cfg.lidar and state.get("lidar") is not None:
            self._draw_lidar(draw, state, corners, to_frame)
        for box, cat in zip(to_frame(corners), cats):
            draw.polygon([tuple(q) for q in box], fill=tuple(int(c) for c in COLOURS[cat]))
        ego_px = to_frame(ego_box)
        draw.polygon([tuple(q) for q in ego_px], fill=tuple(int(c) for c in COLOURS[CAT_EGO]), outline=(255, 255, 255))
        c, s = math.cos(ego.heading), math.sin(ego.heading)  # heading tick over the front half, centre left clear
        tick = to_frame(np.array([[ego.x + 0.2 * p.length_m * c, ego.y + 0.2 * p.length_m * s],
                                  [ego.x + 0.5 * p.length_m * c, ego.y + 0.5 * p.length_m * s]]))
        draw.line([tuple(q) for q in tick], fill=(255, 255, 255), width=1)
        for box in to_frame(corners[hit]):  # what the ego hits: its outline over the ego's fill
            draw.polygon([tuple(q) for q in box], outline=CRASH_OUTLINE, width=2)
        ref = prep.reference
        wps = to_frame(np.stack(ref.coords_at(state["reference_s_m"] + np.asarray(state["waypoint_offsets_m"])), 1))
        for x, y in wps:
            draw.ellipse([x - 2, y - 2, x + 2, y + 2], fill=WAYPOINT)
        frame = np.array(img)
        if cfg.overlay:
            drivable = getattr(prep.converted, "drivable", None)
            off_road = drivable is not None and bool(prep.outside_road(ego_box).any())
            self._overlay(frame, state, bool(hit.any()), off_road)
        return frame

    def _draw_lidar(self, draw: ImageDraw.ImageDraw, state: Mapping[str, Any], corners: np.ndarray, to_frame) -> None:
        lidar, ego = state["lidar"], state["ego"]
        dist = np.asarray(lidar.scan(ego.x, ego.y, ego.heading, corners), dtype=np.float64)
        rng = float(lidar.config.range_m)
        angles = ego.heading + np.asarray(lidar.config.beam_angles_rad)
        ends = np.stack([ego.x + np.minimum(dist, rng) * np.cos(angles), ego.y + np.minimum(dist, rng) * np.sin(angles)], 1)
        origin = tuple(to_frame(np.array([ego.x, ego.y])))
        for end, d in zip(to_frame(ends), dist):
            draw.line([origin, tuple(end)], fill=LIDAR_HIT if d < rng else LIDAR_FREE, width=1)

    def _overlay(self, frame: np.ndarray, state: Mapping[str, Any], crash: bool, off_road: bool) -> None:
        ep, step = state["episode"], int(state["step"])
        key = id(state["prep"])
        reward, cost = float(ep.get("reward", 0.0)), float(ep.get("cost", 0.0))
        d_reward = d_cost = None
        if self._last is not None and self._last[0] == key and self._last[1] == step - 1:
            d_reward, d_cost = reward - self._last[2], cost - self._last[3]
        self._last = (key, step, reward, cost)
        lines = [f"step {step}", f"speed {state['ego'].speed_mps:5.1f} m/s",
                 f"reward {reward:7.1f}" + (f" ({d_reward:+.2f})" if d_reward is not None else ""),
                 f"cost {cost:5.1f}" + (f" ({d_cost:+.0f})" if d_cost is not None else ""),
                 f"RC {100.0 * float(state['route_completion']):3.0f} %"]
        lines += ["CRASH"] * crash + ["OFF ROAD"] * off_road
        lines += [f"{k} {v}" for k, v in state.get("extras", {}).items() if k != "s2c" and np.isscalar(v)]
        _darken(frame, 0, 0, 150, 8 + 14 * len(lines))
        img = Image.fromarray(frame)
        draw = ImageDraw.Draw(img)
        for i, text in enumerate(lines):
            draw.text((5, 4 + 14 * i), text, fill=(255, 80, 80) if text in ("CRASH", "OFF ROAD") else (240, 240, 240),
                      font=self._font)
        s2c = state.get("extras", {}).get("s2c")
        if s2c is not None:
            _draw_s2c(frame, draw, np.asarray(s2c, dtype=np.float64).reshape(-1), self._font)
        legend = self._legend
        n = frame.shape[0]
        img.paste(legend, (n - legend.width, n - legend.height))
        frame[:] = np.asarray(img)


def _draw_s2c(frame: np.ndarray, draw: ImageDraw.ImageDraw, p: np.ndarray, font) -> None:
    """Bars of the S2C distribution (soonest bin left; the last bin = no cost within the horizon)."""
    n = frame.shape[1]
    w, h = 4 * len(p) + 8, 60
    x0 = n - w - 4
    _darken(frame, x0 - 2, 0, n, h)
    draw.text((x0, 2), f"S2C  P(cost) {1.0 - p[-1]:.2f}", fill=(240, 240, 240), font=font)
    top = p.max() if p.max() > 0 else 1.0
    for i, v in enumerate(p):
        bh = int(round(38 * v / top))
        colour = (80, 215, 80) if i == len(p) - 1 else (235, 90, 70)
        draw.rectangle([x0 + 4 * i, h - 4 - bh, x0 + 4 * i + 2, h - 4], fill=colour)


def _darken(frame: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> None:
    region = frame[max(y0, 0):y1, max(x0, 0):x1]
    region //= 2


def _crop(image: np.ndarray, u0: int, v0: int, size: int) -> np.ndarray:
    """image[v0:v0+size, u0:u0+size] with the background where the window leaves the image."""
    h, w = image.shape[:2]
    if 0 <= v0 and v0 + size <= h and 0 <= u0 and u0 + size <= w:
        return image[v0:v0 + size, u0:u0 + size].copy()
    out = _background(size).copy()  # (filling by broadcasting a colour is ~20x slower than this copy)
    a, b = max(v0, 0), min(v0 + size, h)
    c, d = max(u0, 0), min(u0 + size, w)
    if a < b and c < d:
        out[a - v0:b - v0, c - u0:d - u0] = image[a:b, c:d]
    return out


_BACKGROUNDS: dict[int, np.ndarray] = {}


def _background(size: int) -> np.ndarray:
    bg = _BACKGROUNDS.get(size)
    if bg is None:
        bg = np.asarray(Image.new("RGB", (size, size), BACKGROUND))
        _BACKGROUNDS[size] = bg
    return bg


def _font(size: int):
    try:
        return ImageFont.load_default(size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def _legend(font) -> Image.Image:
    names = CATEGORY_NAMES
    img = Image.new("RGB", (84, 12 * len(names) + 6), (14, 15, 17))
    draw = ImageDraw.Draw(img)
    for i, name in enumerate(names):
        y = 3 + 12 * i
        draw.rectangle([4, y + 2, 12, y + 9], fill=tuple(int(c) for c in COLOURS[i]))
        draw.text((17, y), name, fill=(220, 220, 220), font=_font(10) if font is not None else None)
    return img


# ----------------------------------------------------------------------------- human mode
def display_available() -> bool:
    """A window can be opened: a display on Linux/BSD, always on macOS and Windows."""
    if sys.platform.startswith(("win", "darwin")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


NO_DISPLAY_MESSAGE = ("render_mode='human': no display (DISPLAY is not set), so no window opens; use "
                      "render_mode='rgb_array', or `srpl-sumo evaluate ... --video DIR` to write videos")


class HumanWindow:
    """A Tk window that shows each frame at the env's rate; without a display it says so once (one line on stderr)."""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self._root = None
        self._label = None
        self._photo = None
        self._due = 0.0
        self.disabled = False

    def show(self, frame: np.ndarray) -> None:
        if self.disabled:
            return
        if self._root is None and not self._open():
            return
        from PIL import ImageTk

        self._photo = ImageTk.PhotoImage(Image.fromarray(frame))
        self._label.configure(image=self._photo)
        wait = self._due - time.monotonic()  # at most `fps` frames a second: the episode in real time
        if wait > 0:
            time.sleep(wait)
        self._due = max(time.monotonic(), self._due) + 1.0 / self.fps
        self._root.update()

    def _open(self) -> bool:
        message = NO_DISPLAY_MESSAGE
        if display_available():
            try:
                import tkinter

                self._root = tkinter.Tk()
                self._root.title("srpl-sumo")
                self._label = tkinter.Label(self._root)
                self._label.pack()
                return True
            except Exception as e:  # noqa: BLE001 - no Tk, or the display refuses the connection
                message = f"render_mode='human': cannot open a window ({type(e).__name__}: {e}); use render_mode='rgb_array'"
        print(" ".join(message.split()), file=sys.stderr)
        self.disabled = True
        return False

    def close(self) -> None:
        if self._root is not None:
            try:
                self._root.destroy()
            except Exception:  # noqa: BLE001 - already gone with the display
                pass
            self._root = None


class EnvRenderer:
    """What `ScenarioDrivingEnv.render()` delegates to: a frame renderer plus, in human mode, a window."""

    def __init__(self, mode: str, config: RenderConfig | None = None, fps: float = 10.0) -> None:
        self.mode = mode
        self.frames = FrameRenderer(config)
        self.window = HumanWindow(fps) if mode == "human" else None

    def render(self, state: Mapping[str, Any] | None) -> np.ndarray | None:
        frame = self.frames.render(state)
        if self.window is None:
            return frame
        self.window.show(frame)
        return None

    def close(self) -> None:
        if self.window is not None:
            self.window.close()
