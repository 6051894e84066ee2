"""Writes urdf/lwa3_sdh.urdf and urdf/sdh_tactile_pads.json from the reference numbers.

Run from anywhere: ``python3 urdf/generate_lwa3_sdh.py``. The generated files are committed; this
script is their source, so that inertias, pad frames and texel layouts stay consistent with one
another. Numbers come from ``shared/reference/robot.md`` (lengths in m, angles in rad).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PI = math.pi

# ---- stand: the arm's mount plate sits on a pedestal beside the table ----
PEDESTAL_HEIGHT = 0.70  # top of the pedestal (the arm's mount plate) above the floor (world z = 0)

# ---- arm: (name, origin xyz, origin rpy, limit, effort, mass) from the LWA3 table ----
# The table's 1.5708 is pi/2 rounded; pi/2 itself keeps the arm exactly straight at q = 0.
ARM_JOINTS = [
    ("arm_1", (0.0, 0.0, -0.30), (0.0, 0.0, PI), 6.25, 370.0, 3.6),
    ("arm_2", (0.0, 0.0, 0.0), (PI / 2, 0.0, 0.0), 1.97, 370.0, 3.6),
    ("arm_3", (0.0, -0.328, 0.0), (-PI / 2, 0.0, 0.0), 6.25, 176.0, 2.0),
    ("arm_4", (0.0, 0.0, 0.0), (PI / 2, 0.0, 0.0), 1.97, 176.0, 2.0),
    ("arm_5", (0.0, -0.2765, 0.0), (-PI / 2, 0.0, 0.0), 6.25, 41.6, 1.2),
    ("arm_6", (0.0, 0.0, 0.0), (PI / 2, 0.0, 0.0), 1.97, 20.1, 1.2),
    ("arm_7", (0.0, -0.237448, 0.0), (-PI / 2, 0.0, 0.0), 6.25, 9.6, 1.0),
]
ARM_VELOCITY = 2.0

# Main body of each arm link as a cylinder (radius, axis "z" or "-y", extent along the axis).
# Odd links (after joints 1, 3, 5, 7) carry the segment above them along +z of their own frame
# (their frame sits at the lower end, z pointing back to the mount); even links carry the first
# half of the next segment along -y of their frame.
ARM_BODIES = {
    "arm_1": (0.060, "z", 0.0, 0.30),
    "arm_2": (0.060, "-y", 0.0, 0.164),
    "arm_3": (0.050, "z", 0.0, 0.164),
    "arm_4": (0.050, "-y", 0.0, 0.138),
    "arm_5": (0.040, "z", 0.0, 0.138),
    "arm_6": (0.040, "-y", 0.0, 0.119),
    "arm_7": (0.035, "z", 0.0, 0.118),
}
# Joint housings: a sphere at the origin of the link that carries the joint's module.
ARM_HOUSINGS = {"arm_2": 0.065, "arm_4": 0.055, "arm_6": 0.045}

# ---- hand ----
FINGER_BASE_HEIGHT = 0.0745
FINGER_BASE_XY = {
    "finger_1": (0.01905, 0.033),
    "finger_2": (0.01905, -0.033),
    "thumb": (-0.03811, 0.0),
}
KNUCKLE_TO_PROXIMAL = 0.0165
PROXIMAL_LENGTH = 0.0865
DISTAL_LENGTH = 0.0685
MASS_PALM, MASS_KNUCKLE, MASS_PROXIMAL, MASS_DISTAL = 1.03, 0.047, 0.167, 0.093
HAND_VELOCITY = 1.5  # rad/s, a plausible SDH joint speed
EFFORT_KNUCKLE, EFFORT_PROXIMAL, EFFORT_DISTAL = 2.1, 2.1, 1.4
PALM_CENTRE_HEIGHT = 0.15

# Finger link boxes (x, y, z extents in the link frame).
PROXIMAL_BOX = ((-0.014, 0.0153), (-0.0139, 0.0139), (-0.014, 0.100))
DISTAL_BOX = ((-0.014, 0.0153), (-0.0139, 0.0139), (-0.014, 0.045))
DISTAL_TIP_CYLINDER = (
    0.0145,
    (0.0005, 0.0, 0.054),
)  # radius, centre; axis along y; reaches z 0.0685
PALM_BOX = ((-0.066, 0.047), (-0.061, 0.061), (-0.003, 0.074))

# ---- tactile pads: 6 x 14 texels ----
PAD_ROWS, PAD_COLS = 14, 6
PAD_Y = (-0.010, -0.006, -0.002, 0.002, 0.006, 0.010)
PROXIMAL_PAD_X, PROXIMAL_PAD_Z = 0.0155, (0.0202, 0.0676)
DISTAL_PAD_Z = (0.0188, 0.066)
DISTAL_PAD_X = (0.015, 0.006)
DISTAL_END_NORMAL = (0.848, 0.530)  # (x, z) of the last row's normal
TIP_ARC_FRACTION = 0.75  # the fingertip frame sits this far along the curved part of the distal pad


def rpy_to_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def matrix_to_rpy(m: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (R = Rz(y) Ry(p) Rx(r)) of a rotation matrix, with roll 0 at gimbal lock."""
    sp = -m[2, 0]
    if abs(sp) > 1.0 - 1e-12:
        p = math.copysign(PI / 2, sp)
        r = 0.0
        y = math.atan2(-m[0, 1], m[1, 1])
    else:
        p = math.asin(sp)
        r = math.atan2(m[2, 1], m[2, 2])
        y = math.atan2(m[1, 0], m[0, 0])
    out = (r, p, y)
    assert np.allclose(rpy_to_matrix(out), m, atol=1e-12)
    return out


def num(v: float) -> str:
    """Shortest text that reads back as the same double (so pi stays pi to the last bit)."""
    v = float(v)
    return "0" if v == 0.0 else repr(v)


def fmt(values: tuple[float, ...] | list[float] | np.ndarray) -> str:
    return " ".join(num(v) for v in values)


def cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float]:
    """(about the axis, about a perpendicular axis through the centre)."""
    return 0.5 * m * r * r, m * (3 * r * r + h * h) / 12.0


def box_inertia(m: float, ext: tuple[tuple[float, float], ...]) -> tuple[float, float, float]:
    a, b, c = (hi - lo for lo, hi in ext)
    return m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0


class Urdf:
    def __init__(self, name: str) -> None:
        self.lines = ['<?xml version="1.0"?>', f'<robot name="{name}">']

    def comment(self, text: str) -> None:
        self.lines.append(f"  <!-- {text} -->")

    def link(self, name: str, inertial: str = "", collisions: tuple[str, ...] = ()) -> None:
        if not inertial and not collisions:
            self.lines.append(f'  <link name="{name}"/>')
            return
        self.lines.append(f'  <link name="{name}">')
        if inertial:
            self.lines.append(inertial)
        for c in collisions:
            self.lines.append(c)
        self.lines.append("  </link>")

    def joint(
        self,
        name: str,
        kind: str,
        parent: str,
        child: str,
        xyz,
        rpy,
        axis=None,
        limit=None,
        mimic=None,
    ) -> None:
        self.lines.append(f'  <joint name="{name}" type="{kind}">')
        self.lines.append(f'    <parent link="{parent}"/>')
        self.lines.append(f'    <child link="{child}"/>')
        self.lines.append(f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>')
        if axis is not None:
            self.lines.append(f'    <axis xyz="{fmt(axis)}"/>')
        if limit is not None:
            lo, hi, effort, vel = limit
            self.lines.append(
                f'    <limit lower="{num(lo)}" upper="{num(hi)}" '
                f'effort="{num(effort)}" velocity="{num(vel)}"/>'
            )
        if mimic is not None:
            self.lines.append(f'    <mimic joint="{mimic}" multiplier="1" offset="0"/>')
        self.lines.append("  </joint>")

    def text(self) -> str:
        return "\n".join([*self.lines, "</robot>", ""])


def inertial(mass: float, com, diag) -> str:
    ixx, iyy, izz = diag
    return (
        f'    <inertial>\n      <origin xyz="{fmt(com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{num(mass)}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" '
        f'iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n'
        "    </inertial>"
    )


def collision(shape: str, xyz, rpy=(0.0, 0.0, 0.0)) -> str:
    return (
        f'    <collision>\n      <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n'
        f"      <geometry>{shape}</geometry>\n    </collision>"
    )


def box_collision(ext) -> str:
    size = [hi - lo for lo, hi in ext]
    centre = [(hi + lo) / 2 for lo, hi in ext]
    return collision(f'<box size="{fmt(size)}"/>', centre)


def distal_profile(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inner surface of the distal link in its x-z plane at arc length s from the pad's first row.

    A flat stretch at x = 0.015 (normal +x), then a circular arc tangent to it that ends at
    x = 0.006 with the reference end normal; rows are equally spaced in arc length (a flexible
    sensor sheet of constant pitch). Returns points (n, 2) and unit normals (n, 2) as (x, z).
    """
    theta_end = math.atan2(DISTAL_END_NORMAL[1], DISTAL_END_NORMAL[0])
    x0, x1 = DISTAL_PAD_X
    z0, z1 = DISTAL_PAD_Z
    radius = (x0 - x1) / (1.0 - math.cos(theta_end))
    z_arc = z1 - radius * math.sin(theta_end)
    flat = z_arc - z0
    points, normals = [], []
    for si in np.atleast_1d(s):
        if si <= flat:
            points.append((x0, z0 + si))
            normals.append((1.0, 0.0))
        else:
            th = (si - flat) / radius
            points.append((x0 - radius + radius * math.cos(th), z_arc + radius * math.sin(th)))
            normals.append((math.cos(th), math.sin(th)))
    return np.array(points), np.array(normals)


def distal_profile_length() -> tuple[float, float]:
    """(flat length, total length) of the distal pad profile."""
    theta_end = math.atan2(DISTAL_END_NORMAL[1], DISTAL_END_NORMAL[0])
    radius = (DISTAL_PAD_X[0] - DISTAL_PAD_X[1]) / (1.0 - math.cos(theta_end))
    flat = DISTAL_PAD_Z[1] - radius * math.sin(theta_end) - DISTAL_PAD_Z[0]
    return flat, flat + radius * theta_end


def surface_frame(
    point_xz, normal_xz
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Pad frame at a surface point: z the outward normal, x along the finger to the tip."""
    nx, nz = normal_xz
    z_axis = np.array([nx, 0.0, nz])
    x_axis = np.array([-nz, 0.0, nx])
    y_axis = np.cross(z_axis, x_axis)
    rot = np.column_stack([x_axis, y_axis, z_axis])
    return (float(point_xz[0]), 0.0, float(point_xz[1])), matrix_to_rpy(rot)


def pads() -> dict:
    proximal_z = np.linspace(*PROXIMAL_PAD_Z, PAD_ROWS)
    prox_pos = [(PROXIMAL_PAD_X, y, z) for z in proximal_z for y in PAD_Y]
    prox_nrm = [(1.0, 0.0, 0.0)] * (PAD_ROWS * PAD_COLS)
    _, total = distal_profile_length()
    pts, nrm = distal_profile(np.linspace(0.0, total, PAD_ROWS))
    dist_pos = [(p[0], y, p[1]) for p in pts for _ in [0] for y in PAD_Y]
    dist_nrm = [(n[0], 0.0, n[1]) for n in nrm for _ in PAD_Y]
    # Distal: 68 active texels. First row off; the outer columns of rows 10-12 and the two outer
    # columns on each side of the last row cut off by the rounded tip.
    dist_active = np.ones((PAD_ROWS, PAD_COLS), dtype=bool)
    dist_active[0, :] = False
    dist_active[10:13, [0, 5]] = False
    dist_active[13, [0, 1, 4, 5]] = False
    assert dist_active.sum() == 68
    out = {
        "description": (
            "SDH tactile pads: 6 columns x 14 rows of texels per pad, row-major (row 0 nearest the "
            "finger base, column 0 at the most negative y). Positions (m) and unit outward normals "
            "in the frame of `link`; `frame` is the pad's named frame (z along the pad normal at "
            "its centre). Generated by urdf/generate_lwa3_sdh.py."
        ),
        "rows": PAD_ROWS,
        "cols": PAD_COLS,
        "pads": [],
    }
    for finger, (prox, dist) in {
        "finger_1": ("finger_12", "finger_13"),
        "finger_2": ("finger_22", "finger_23"),
        "thumb": ("thumb_2", "thumb_3"),
    }.items():
        for seg, pos, nrm_, active in (
            (prox, prox_pos, prox_nrm, np.ones(PAD_ROWS * PAD_COLS, dtype=bool)),
            (dist, dist_pos, dist_nrm, dist_active.ravel()),
        ):
            out["pads"].append(
                {
                    "name": f"{seg}_pad",
                    "finger": finger,
                    "link": f"{seg}_link",
                    "frame": f"{seg}_pad",
                    "positions": [[round(v, 9) for v in p] for p in pos],
                    "normals": [[round(v, 12) for v in n] for n in nrm_],
                    "active": [bool(a) for a in active],
                }
            )
    return out


def build() -> str:
    u = Urdf("lwa3_sdh")
    u.comment("Schunk LWA3 (7 DoF) with the Schunk Dextrous Hand (SDH, 7 actuated DoF), mounted")
    u.comment(
        "upright on a pedestal beside a table. Generated by urdf/generate_lwa3_sdh.py; edit that."
    )
    u.comment("world: the floor under the pedestal, z up. The table is expected towards +x.")
    u.link("world")
    ped = ((-0.15, 0.15), (-0.15, 0.15), (0.0, PEDESTAL_HEIGHT))
    u.link(
        "pedestal_link",
        inertial(40.0, (0, 0, PEDESTAL_HEIGHT / 2), box_inertia(40.0, ped)),
        (box_collision(ped),),
    )
    u.joint("pedestal_joint", "fixed", "world", "pedestal_link", (0, 0, 0), (0, 0, 0))
    u.comment("The arm's kinematic block hangs down at q = 0; the mount (rpy pi 0 0) stands it up.")
    u.link("arm_base_link")
    u.joint(
        "arm_mount", "fixed", "pedestal_link", "arm_base_link", (0, 0, PEDESTAL_HEIGHT), (PI, 0, 0)
    )

    parent = "arm_base_link"
    for name, xyz, rpy, lim, effort, mass in ARM_JOINTS:
        radius, axis, lo, hi = ARM_BODIES[name]
        length = hi - lo
        mid = (lo + hi) / 2
        i_ax, i_perp = cylinder_inertia(mass, radius, length)
        if axis == "z":
            com, diag = (0.0, 0.0, mid), (i_perp, i_perp, i_ax)
            cols = [collision(f'<cylinder radius="{radius}" length="{num(length)}"/>', com)]
        else:
            com, diag = (0.0, -mid, 0.0), (i_perp, i_ax, i_perp)
            cols = [
                collision(
                    f'<cylinder radius="{radius}" length="{num(length)}"/>', com, (PI / 2, 0, 0)
                )
            ]
        if name in ARM_HOUSINGS:
            cols.append(collision(f'<sphere radius="{ARM_HOUSINGS[name]}"/>', (0, 0, 0)))
        link = f"{name}_link"
        u.link(link, inertial(mass, com, diag), tuple(cols))
        u.joint(
            name, "revolute", parent, link, xyz, rpy, (0, 0, 1), (-lim, lim, effort, ARM_VELOCITY)
        )
        parent = link

    u.comment(
        "Hand. The flange (arm_7_link origin) faces along -z of arm_7_link; the palm's z is the"
    )
    u.comment("hand's approach axis, away from the arm.")
    palm_size = [hi - lo for lo, hi in PALM_BOX]
    palm_inertia = tuple(
        MASS_PALM * (palm_size[(i + 1) % 3] ** 2 + palm_size[(i + 2) % 3] ** 2) / 12
        for i in range(3)
    )
    palm_centre_box = [(hi + lo) / 2 for lo, hi in PALM_BOX]
    u.link(
        "palm_link", inertial(MASS_PALM, palm_centre_box, palm_inertia), (box_collision(PALM_BOX),)
    )
    u.joint("palm_joint", "fixed", "arm_7_link", "palm_link", (0, 0, 0), (PI, 0, 0))
    u.link("palm_centre")
    u.joint(
        "palm_centre_joint",
        "fixed",
        "palm_link",
        "palm_centre",
        (0, 0, PALM_CENTRE_HEIGHT),
        (0, 0, 0),
    )

    knuckle_h = KNUCKLE_TO_PROXIMAL
    knuckle_inertia = cylinder_inertia(MASS_KNUCKLE, 0.015, knuckle_h)
    prox_inertia = box_inertia(MASS_PROXIMAL, PROXIMAL_BOX)
    dist_inertia = box_inertia(MASS_DISTAL, DISTAL_BOX)
    prox_com = [(hi + lo) / 2 for lo, hi in PROXIMAL_BOX]
    dist_com = [0.0, 0.0, 0.025]
    _, total = distal_profile_length()
    pad_point, pad_normal = distal_profile(np.array([total / 2]))
    distal_pad_xyz, distal_pad_rpy = surface_frame(pad_point[0], pad_normal[0])
    flat, _ = distal_profile_length()
    tip_s = flat + TIP_ARC_FRACTION * (total - flat)
    tip_point, tip_normal = distal_profile(np.array([tip_s]))
    tip_xyz, tip_rpy = surface_frame(tip_point[0], tip_normal[0])
    prox_pad_xyz, prox_pad_rpy = surface_frame(
        (PROXIMAL_PAD_X, sum(PROXIMAL_PAD_Z) / 2), (1.0, 0.0)
    )

    fingers = [
        # (finger, base link, base joint, kind, axis, mimic, proximal, distal)
        ("finger_1", "finger_11", "knuckle", "revolute", (0, 0, 1), None, "finger_12", "finger_13"),
        (
            "finger_2",
            "finger_21",
            "finger_21",
            "revolute",
            (0, 0, -1),
            "knuckle",
            "finger_22",
            "finger_23",
        ),
        ("thumb", "thumb_1", "thumb_1", "fixed", None, None, "thumb_2", "thumb_3"),
    ]
    for finger, base, base_joint, kind, axis, mimic, prox, dist in fingers:
        bx, by = FINGER_BASE_XY[finger]
        rpy = (0, 0, PI) if finger != "thumb" else (0, 0, 0)
        u.comment(
            f"{finger}: base {base}, proximal {prox}, distal {dist}; "
            "inner (tactile) side +x, flexion about y"
        )
        u.link(
            f"{base}_link",
            inertial(
                MASS_KNUCKLE,
                (0, 0, knuckle_h / 2),
                (knuckle_inertia[1], knuckle_inertia[1], knuckle_inertia[0]),
            ),
            (collision(f'<cylinder radius="0.015" length="{knuckle_h}"/>', (0, 0, knuckle_h / 2)),),
        )
        limit = (0.0, PI / 2, EFFORT_KNUCKLE, HAND_VELOCITY) if kind == "revolute" else None
        u.joint(
            base_joint,
            kind,
            "palm_link",
            f"{base}_link",
            (bx, by, FINGER_BASE_HEIGHT),
            rpy,
            axis,
            limit,
            mimic,
        )
        u.link(
            f"{prox}_link",
            inertial(MASS_PROXIMAL, prox_com, prox_inertia),
            (box_collision(PROXIMAL_BOX),),
        )
        u.joint(
            prox,
            "revolute",
            f"{base}_link",
            f"{prox}_link",
            (0, 0, knuckle_h),
            (0, 0, 0),
            (0, 1, 0),
            (-PI / 2, PI / 2, EFFORT_PROXIMAL, HAND_VELOCITY),
        )
        r_tip, c_tip = DISTAL_TIP_CYLINDER
        u.link(
            f"{dist}_link",
            inertial(MASS_DISTAL, dist_com, dist_inertia),
            (
                box_collision(DISTAL_BOX),
                collision(
                    f'<cylinder radius="{r_tip}" length="{num(2 * DISTAL_BOX[1][1])}"/>',
                    c_tip,
                    (PI / 2, 0, 0),
                ),
            ),
        )
        u.joint(
            dist,
            "revolute",
            f"{prox}_link",
            f"{dist}_link",
            (0, 0, PROXIMAL_LENGTH),
            (0, 0, 0),
            (0, 1, 0),
            (-PI / 2, PI / 2, EFFORT_DISTAL, HAND_VELOCITY),
        )
        for seg, xyz, frpy in (
            (prox, prox_pad_xyz, prox_pad_rpy),
            (dist, distal_pad_xyz, distal_pad_rpy),
        ):
            u.link(f"{seg}_pad")
            u.joint(f"{seg}_pad_joint", "fixed", f"{seg}_link", f"{seg}_pad", xyz, frpy)
        u.link(f"{finger}_tip")
        u.joint(f"{finger}_tip_joint", "fixed", f"{dist}_link", f"{finger}_tip", tip_xyz, tip_rpy)
        u.link(f"{finger}_end")
        u.joint(
            f"{finger}_end_joint",
            "fixed",
            f"{dist}_link",
            f"{finger}_end",
            (0, 0, DISTAL_LENGTH),
            (0, 0, 0),
        )
    return u.text()


def main() -> None:
    (HERE / "lwa3_sdh.urdf").write_text(build())
    (HERE / "sdh_tactile_pads.json").write_text(json.dumps(pads(), indent=1) + "\n")


if __name__ == "__main__":
    main()
