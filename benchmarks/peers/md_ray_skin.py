"""How close to a box a Bullet ray may start and still hit it: MetaDrive's side detector against its line bodies.

Run with the MetaDrive venv's python (panda3d's Bullet, as MetaDrive 0.4.3 ships it); imports nothing from srpl_sumo.

    .peers/metadrive/venv/bin/python benchmarks/peers/md_ray_skin.py

A box of MetaDrive's line-body size (half extents 7 x 0.0375 x 1 m, `BaseBlock._construct_lane_line_segment`) is
cast at by `rayTestClosest` from points outside its long side, at three angles and two ray lengths and for a wide
box too; bisection gives the largest gap between the ray's start and the box's side at which the ray reports no
hit. `env.lines.RAY_SKIN_M` is that gap.
"""

import argparse
import math


def skin(half_x: float, half_y: float, angle: float, length: float) -> float:
    from panda3d.bullet import BulletBoxShape, BulletGhostNode, BulletWorld
    from panda3d.core import BitMask32, NodePath, Point3, Vec3

    world, root = BulletWorld(), NodePath("root")
    node = BulletGhostNode("line")
    node.addShape(BulletBoxShape(Vec3(half_x, half_y, 1.0)))
    node.setIntoCollideMask(BitMask32.bit(3))
    root.attachNewNode(node)
    world.attachGhost(node)
    lo, hi = half_y, half_y + 0.2
    for _ in range(40):
        y = 0.5 * (lo + hi)
        end = Point3(length * math.cos(angle), y + length * math.sin(angle), 0.5)
        if world.rayTestClosest(Point3(0, y, 0.5), end, BitMask32.bit(3)).hasHit():
            hi = y
        else:
            lo = y
    return hi - half_y


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    print(f"{'box half extents m':<20} {'ray angle to the side':<22} {'ray m':>5} {'no hit within m':>16}")
    for half in ((7.0, 0.0375), (1.0, 0.0375), (7.0, 0.5)):
        for angle in (-math.pi / 2, -math.pi / 4, -0.1):
            for length in (50.0, 25.0):
                print(f"{half!s:<20} {math.degrees(-angle):<22.1f} {length:5.0f} {skin(*half, angle, length):16.4f}")
