"""The same co-simulation in `sumo-gui`, through TraCI: what `srpl-sumo watch` shows.

libsumo stays the training and evaluation path; this module is the only one importing `traci`. A
`GuiSession` has the interface of `SumoSession`, so the env drives the GUI's SUMO exactly as it drives
libsumo (same command line, same seed, hence the same episode), and its `sumo` attribute answers the
libsumo API with libsumo's exception classes, so the traffic code's error handling is unchanged.
Objects SUMO does not drive (replayed vehicles, parked cars, pedestrians, the ego when it is off the
network) are drawn as GUI polygons by `GuiBoxes`, which does not change the simulation.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import libsumo
import numpy as np

from .session import SimulationError, SumoOptions, check_input_file, sumo_command

VIEW = "View #0"


def sumo_gui_binary() -> str:
    """The sumo-gui of the eclipse-sumo wheel (or of SUMO_HOME, or on PATH)."""
    candidates = []
    try:
        import sumo

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / "sumo-gui")
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        candidates.append(Path(os.environ["SUMO_HOME"]) / "bin" / "sumo-gui")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which("sumo-gui")
    if not found:
        raise FileNotFoundError("sumo-gui: not found (pip install eclipse-sumo, or set SUMO_HOME)")
    return found


class _Domain:
    """A TraCI domain whose calls raise libsumo's exception classes, as the traffic code expects."""

    def __init__(self, domain: Any) -> None:
        self._domain = domain

    def __getattr__(self, name: str) -> Any:
        import traci

        attr = getattr(self._domain, name)
        if not callable(attr):
            return attr

        def call(*args: Any, **kwargs: Any) -> Any:
            try:
                return attr(*args, **kwargs)
            except traci.TraCIException as e:
                raise libsumo.TraCIException(str(e)) from None
            except traci.FatalTraCIError as e:
                raise libsumo.FatalTraCIError(str(e)) from None

        setattr(self, name, call)
        return call


class TraciAsLibsumo:
    """`session.sumo` for a GUI session: traci's connection behind libsumo's names and exceptions."""

    DOMAINS = ("vehicle", "simulation", "lane", "edge", "route", "vehicletype", "polygon", "poi", "gui", "person")

    def __init__(self, connection: Any) -> None:
        for name in self.DOMAINS:
            setattr(self, name, _Domain(getattr(connection, name)))
        self._connection = connection

    def simulationStep(self, step: float = 0.0) -> Any:  # noqa: N802 - libsumo's name
        return _Domain(self._connection).simulationStep(step)


class GuiSession:
    """`SumoSession`'s interface on a sumo-gui started through TraCI (one GUI per session)."""

    def __init__(self, options: SumoOptions | None = None, delay_ms: float = 100.0,
                 window_size: tuple[int, int] = (1000, 800), quit_on_end: bool = False) -> None:
        self.options = options or SumoOptions()
        self.delay_ms = float(delay_ms)
        self.window_size = window_size
        self.quit_on_end = quit_on_end
        self.scenario = ""
        self.loads = 0
        self.warm_loads = 0
        self.sumo: TraciAsLibsumo | None = None
        self.pre_step: Callable[[], None] | None = None
        """Called before every simulation step (the watch command updates the drawn boxes there)."""
        self._conn = None
        self._log = None
        self._label = f"srpl-sumo-gui-{os.getpid()}-{id(self)}"

    @property
    def started(self) -> bool:
        return self._conn is not None

    def load(self, net_file: str | os.PathLike, route_files: Sequence[str | os.PathLike], seed: int,
             scenario: str = "") -> None:
        """Start sumo-gui on the first load, `traci.load` on later ones (the same arguments as libsumo's)."""
        import traci

        self.scenario = scenario or Path(net_file).stem
        check_input_file(net_file, "net_file")
        for route_file in route_files:
            check_input_file(route_file, "route_file")
        args = sumo_command(net_file, route_files, seed, self.options)
        gui_args = ["--start", "--delay", repr(self.delay_ms), "--quit-on-end", str(self.quit_on_end).lower(),
                    "--window-size", f"{self.window_size[0]},{self.window_size[1]}"]
        try:
            if self._conn is None:
                if self._log is None:
                    self._log = open(os.devnull, "w")  # sumo-gui's console chatter
                traci.start([sumo_gui_binary()] + args + gui_args, label=self._label, stdout=self._log)
                self._conn = traci.getConnection(self._label)
                self.sumo = TraciAsLibsumo(self._conn)
            else:
                self._conn.load(args + gui_args)
        except (traci.TraCIException, traci.FatalTraCIError, OSError) as e:
            self._conn = None
            raise SimulationError(self.scenario, "load (sumo-gui)", e) from None
        self.loads += 1

    def step(self) -> None:
        import traci

        if self.pre_step is not None:
            self.pre_step()
        try:
            self._conn.simulationStep()
        except (traci.TraCIException, traci.FatalTraCIError) as e:
            raise SimulationError(self.scenario, "simulationStep (sumo-gui)", e) from None

    @property
    def time_s(self) -> float:
        return self._conn.simulation.getTime()

    def screenshot(self, path: str | os.PathLike, width: int | None = None, height: int | None = None,
                   timeout_s: float = 10.0) -> Path:
        """Save the GUI view (the window's size unless given) as an image; SUMO draws it at the next step,
        which this call makes."""
        path = Path(path).resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            path.unlink()
        self.sumo.gui.screenshot(VIEW, str(path), width or -1, height or -1)  # -1: the view's own size
        self.step()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not (path.exists() and path.stat().st_size > 0):
            time.sleep(0.05)
        if not path.exists():
            raise SimulationError(self.scenario, "screenshot", f"{path}: not written by sumo-gui")
        return path

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.close()
            except Exception:  # noqa: BLE001 - the window may have been closed by hand
                pass
            self._conn = None
            self.sumo = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> "GuiSession":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class GuiBoxes:
    """Oriented boxes drawn as filled GUI polygons, added, moved and removed by id every step."""

    def __init__(self, session: GuiSession, layer: int = 20) -> None:
        self.session = session
        self.layer = layer
        self._shown: set[str] = set()

    def update(self, boxes: dict[str, tuple[np.ndarray, tuple[int, int, int]]]) -> None:
        """`boxes`: id -> (corners (4, 2), RGB); ids not given any more are removed."""
        polygon = self.session.sumo.polygon
        for pid, (corners, rgb) in boxes.items():
            shape = [(float(x), float(y)) for x, y in corners]
            try:
                if pid in self._shown:
                    polygon.setShape(pid, shape)
                else:
                    polygon.add(pid, shape, (*(int(c) for c in rgb), 255), fill=True, layer=self.layer)
                    self._shown.add(pid)
            except libsumo.TraCIException:
                self._shown.discard(pid)
        for pid in self._shown - set(boxes):
            try:
                polygon.remove(pid)
            except libsumo.TraCIException:
                pass
            self._shown.discard(pid)
