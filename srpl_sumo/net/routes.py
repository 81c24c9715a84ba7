"""The route file: vTypes `bg` (IDM car-following) and `ego`, one `<route>` per routed plan. No vehicles:
the simulation adds them itself through libsumo."""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..utils.io import atomic_write_text
from .traffic import VehiclePlan

BG_VTYPE = {
    "id": "bg", "vClass": "passenger", "carFollowModel": "IDM", "accel": "2.6", "decel": "4.5",
    "emergencyDecel": "9.0", "apparentDecel": "4.5", "sigma": "0", "delta": "4", "stepping": "0.25",
    "tau": "1.0", "minGap": "2.0", "length": "4.5", "width": "1.9", "maxSpeed": "40",
    "speedFactor": "1", "speedDev": "0", "lcStrategic": "1.0", "lcCooperative": "1.0",
    "lcSpeedGain": "0.5", "lcKeepRight": "0", "color": "0.6,0.6,0.6",
}
"""IDM parameters (Treiber's urban values): 2.6 m/s^2 accel, 4.5 comfortable decel, 1 s headway, 2 m gap."""

EGO_VTYPE = {
    "id": "ego", "vClass": "passenger", "accel": "3.0", "decel": "6.0", "emergencyDecel": "9.0",
    "sigma": "0", "tau": "1.0", "minGap": "0.5", "length": "4.5", "width": "1.9", "maxSpeed": "40",
    "speedFactor": "1", "speedDev": "0", "color": "1,0.2,0.2",
}
"""The ego is driven from Python; the env sets its length and width per scenario."""


def _vtype(attrs: dict[str, str]) -> str:
    return "  <vType " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + "/>"


def write_route_file(path: Path, plans: tuple[VehiclePlan, ...], ego_plan: VehiclePlan | None) -> Path:
    lines = ["<routes>", _vtype(BG_VTYPE), _vtype(EGO_VTYPE)]
    for p in (*plans, *([ego_plan] if ego_plan else [])):
        if p.route_id:
            lines.append(f'  <route id={quoteattr(p.route_id)} edges="{" ".join(p.route_edges)}"/>')
    lines.append("</routes>\n")
    return atomic_write_text(path, "\n".join(lines))
