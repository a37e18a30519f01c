"""Writes `planar.xml` and `skeleton.xml` from one anthropometric description.

Run `python -m mjx_compose.models.generate` (or `python models/generate.py`) after
changing a number here; `tests/test_models.py` fails when the committed XML and
this generator disagree.

Anthropometry: D. A. Winter, *Biomechanics and Motor Control of Human Movement*,
4th ed. (2009), Table 4.1 (segment mass fractions, centre-of-mass location and
radius of gyration about the centre of mass, as fractions of segment length) and
Fig. 4.1 (segment lengths as fractions of body height H). Body height H = 1.80 m,
total mass M = 89.57 kg (the paper's figure). Where Winter gives no radius of
gyration (pelvis, thorax-abdomen split, longitudinal axes) the value is marked
"chosen" below.

Frames: world z is up, the figure faces +x, its left is +y. Every joint angle is
0 in the upright reference pose (arms hanging, legs straight).
"""

from __future__ import annotations

import math
import pathlib
import re
from dataclasses import dataclass

H = 1.80
TOTAL_MASS = 89.57

# Winter Table 4.1: mass fraction, COM from proximal end (fraction of length),
# radius of gyration about COM (fraction of length).
WINTER = {
    "hand": (0.006, 0.506, 0.297),
    "forearm": (0.016, 0.430, 0.303),
    "forearm_hand": (0.022, 0.682, 0.468),
    "upper_arm": (0.028, 0.436, 0.322),
    "foot": (0.0145, 0.50, 0.475),
    "shank": (0.0465, 0.433, 0.302),
    "thigh": (0.100, 0.433, 0.323),
    "head_neck": (0.081, 1.000, 0.495),
    "thorax_abdomen": (0.355, 0.63, 0.40),  # rg chosen
    "pelvis": (0.142, 0.105, 0.45),  # rg chosen
}
# Head and neck share Winter's 0.081; the split is chosen.
NECK_FRACTION, HEAD_FRACTION = 0.011, 0.070

# Winter Fig. 4.1 lengths (fractions of H).
ANKLE_HEIGHT = 0.039 * H
SHANK = 0.246 * H
THIGH = 0.245 * H
UPPER_ARM = 0.186 * H
FOREARM = 0.146 * H
HAND = 0.108 * H
FOOT = 0.152 * H
NECK = 0.052 * H
HEAD = 0.130 * H
HIP_HALF_WIDTH = 0.05 * H
SHOULDER_HALF_WIDTH = 0.105 * H
PELVIS_TO_WAIST = 0.10
WAIST_TO_SHOULDER = 0.818 * H - (0.530 * H + 0.08 + PELVIS_TO_WAIST)
HIP_BELOW_PELVIS = 0.08

# Joint-limit exponential springs (paper section II): tau = -s * k1 * (exp(k2 * v) - 1),
# v = violation in degrees, k1 = 10 N m, k2 = 1 / degree, v capped at 4.5 degrees.
SPRING_SCALE = 10.0
SPRING_RATE = 1.0
SPRING_MAX_VIOLATION_DEG = 4.5

# Torque limits (N m), chosen for an adult male (peak joint torques of that order).
TORQUE = {"head": 60, "neck": 100, "waist": 300, "shoulder": 120, "elbow": 90,
          "wrist": 40, "hip": 300, "knee": 300, "ankle": 200}

# The friction cone: MuJoCo's pyramid (condim 3) holds mu along the contact frame's two
# axes but only mu / sqrt(2) between them, so a 3D figure's friction would depend on which
# way it faces (a skeleton pushing up on its hands slid and rolled over when turned 1 rad,
# and got up when turned 0). The planar robot moves along one axis only.
CONE = {True: "pyramidal", False: "elliptic"}
# Line-search steps: with the elliptic cone MuJoCo C's line search needs more than 6 to
# reach what MJX's does. Balance sampled on the skeleton from the same 256 perturbed starts
# (`benchmarks/sampler.py`'s peer): C's labels agreed with MJX's on 0.93 with 6 steps, 0.94
# with 6 iterations, 0.97 with 8 and 8, 0.996 with 12 steps (3 iterations); MJX's labels
# were the same with all of them.
LS_ITERATIONS = {True: 6, False: 12}


def option(planar: bool) -> str:
    return (f'<option timestep="0.002" integrator="implicitfast" iterations="3" '
            f'ls_iterations="{LS_ITERATIONS[planar]}" cone="{CONE[planar]}" jacobian="dense"/>')


SOLVER_NOTE = """\
  Solver: implicitfast (PD damping and joint damping integrated implicitly), dt 2 ms,
  3 solver iterations and {ls} line-search steps: MJX on CPU costs grow with both, and
  docs/design.md records default settings 8x slower. Contacts are explicit sphere/capsule
  pairs (heel and toe: lateral capsules, 2 contacts each) with the floor only (no
  self-collision), condim 3, friction 0.6, {cone} cone{cone_why}. The sensors count a
  geom within 5 mm of the floor as touching (MJX ignores a pair's `gap`, so the
  tolerance lives in the sensors, not in a contact margin).
  Armature 0.05 kg m^2 on every actuated joint keeps stiff PD on light segments stable."""


@dataclass(frozen=True)
class Seg:
    """A segment's mass and principal inertia from Winter's fractions."""

    key: str
    length: float
    radius: float
    fraction: float | None = None

    def mass(self) -> float:
        frac = self.fraction if self.fraction is not None else WINTER[self.key][0]
        return frac * TOTAL_MASS

    def inertia(self) -> tuple[float, float]:
        """(transverse, longitudinal) moments about the COM."""
        rg = WINTER[self.key][2] * self.length
        transverse = self.mass() * rg * rg
        longitudinal = 0.5 * self.mass() * self.radius * self.radius  # chosen: solid cylinder
        return transverse, min(longitudinal, transverse)


def fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def inertial_down(seg: Seg, com_from_top: float) -> str:
    """Inertial element of a segment hanging along -z from its body origin."""
    it, il = seg.inertia()
    return (f'<inertial pos="0 0 {-com_from_top:.6g}" mass="{seg.mass():.6g}" '
            f'diaginertia="{fmt(it, it, il)}"/>')


def inertial_up(seg: Seg, com_from_bottom: float) -> str:
    it, il = seg.inertia()
    return (f'<inertial pos="0 0 {com_from_bottom:.6g}" mass="{seg.mass():.6g}" '
            f'diaginertia="{fmt(it, it, il)}"/>')


class Writer:
    """Collects bodies, actuators, springs and contact pairs for one model."""

    def __init__(self, planar: bool):
        self.planar = planar
        self.actuated: list[tuple[str, float]] = []
        self.pairs: list[str] = []
        self.sites: list[str] = []
        self.lines: list[str] = []

    def joint(self, name: str, axis: tuple[float, float, float], lo: float, hi: float,
              torque_key: str) -> str:
        self.actuated.append((name, TORQUE[torque_key]))
        return (f'<joint name="{name}" axis="{fmt(*axis)}" range="{math.radians(lo):.9g} {math.radians(hi):.9g}" '
                f'class="actuated"/>')

    def contact_geom(self, name: str, body_geom: str) -> str:
        """A floor-contact geom plus a site at each end-sphere centre (one for a sphere),
        whose `framepos` sensors let every backend locate the geom's lowest point."""
        self.pairs.append(name)
        geom = body_geom.replace("<geom ", f'<geom name="{name}" class="contact" ', 1)
        fromto = re.search(r'fromto="([^"]+)"', body_geom)
        ends = ([fromto.group(1).split()[:3], fromto.group(1).split()[3:]] if fromto
                else [re.search(r'pos="([^"]+)"', body_geom).group(1).split()])
        sites = []
        for i, end in enumerate(ends):
            site = f"{name}{i}"
            self.sites.append(site)
            sites.append(f'<site name="{site}" pos="{" ".join(end)}" size="0.005" group="4"/>')
        return " ".join([geom] + sites)


def side_sign(side: str) -> int:
    return 1 if side == "l" else -1


def build(planar: bool) -> str:
    w = Writer(planar)
    pelvis = Seg("pelvis", 0.25, 0.12)
    torso = Seg("thorax_abdomen", WAIST_TO_SHOULDER, 0.13)
    neck = Seg("head_neck", NECK, 0.05, NECK_FRACTION)
    head = Seg("head_neck", HEAD * 2, 0.10, HEAD_FRACTION)
    body = []
    add = body.append

    hinge = w.joint

    # Pelvis: the root. Its COM is at the body origin so the free joint's
    # linear acceleration is the pelvis COM acceleration.
    add('<body name="pelvis" pos="0 0 1.034" childclass="figure">')
    if planar:
        add('<joint name="root_x" type="slide" axis="1 0 0" class="root"/>')
        add('<joint name="root_z" type="slide" axis="0 0 1" class="root"/>')
        add('<joint name="root_pitch" type="hinge" axis="0 1 0" class="root"/>')
    else:
        add('<freejoint name="root"/>')
    it, _ = pelvis.inertia()
    add(f'<inertial pos="0 0 0" mass="{pelvis.mass():.6g}" diaginertia="{fmt(it, it * 0.8, it)}"/>')
    add(w.contact_geom("pelvis_c", '<geom type="sphere" size="0.12" pos="0 0 0"/>'))

    # Torso (thorax + abdomen) above the waist.
    add(f'<body name="torso" pos="0 0 {PELVIS_TO_WAIST}">')
    if planar:
        add(hinge("waist", (0, 1, 0), -45, 90, "waist"))
    else:
        add(hinge("waist_x", (0, 1, 0), -45, 90, "waist"))
        add(hinge("waist_z", (0, 0, 1), -55, 55, "waist"))
        add(hinge("waist_y", (1, 0, 0), -50, 50, "waist"))
    add(inertial_up(torso, 0.63 * WAIST_TO_SHOULDER))
    add(w.contact_geom("torso_c", f'<geom type="capsule" size="0.13" fromto="0 0 0.08 0 0 {WAIST_TO_SHOULDER - 0.08:.4g}"/>'))

    # Neck and head.
    add(f'<body name="neck" pos="0 0 {WAIST_TO_SHOULDER:.6g}">')
    if planar:
        add(hinge("neck", (0, 1, 0), -50, 90, "neck"))
    else:
        add(hinge("neck_x", (0, 1, 0), -50, 90, "neck"))
        add(hinge("neck_z", (0, 0, 1), -60, 60, "neck"))
        add(hinge("neck_y", (1, 0, 0), -80, 80, "neck"))
    add(inertial_up(neck, NECK / 2))
    add(f'<geom type="capsule" size="0.05" fromto="0 0 0 0 0 {NECK:.4g}"/>')
    add(f'<body name="head" pos="0 0 {NECK:.6g}">')
    add(hinge("head" if planar else "head_x", (0, 1, 0), -45, 45, "head"))
    add(inertial_up(head, 0.11))
    add(w.contact_geom("head_c", '<geom type="sphere" size="0.11" pos="0.01 0 0.11"/>'))
    add('</body></body>')

    for side in ("l", "r"):
        s = side_sign(side)
        upper = Seg("upper_arm", UPPER_ARM, 0.045)
        add(f'<body name="upper_arm_{side}" pos="0 {s * SHOULDER_HALF_WIDTH:.4g} {WAIST_TO_SHOULDER - 0.04:.4g}">')
        if planar:
            add(hinge(f"shoulder_{side}", (0, -1, 0), -80, 160, "shoulder"))
        else:
            add(hinge(f"shoulder_y_{side}", (0, -1, 0), -80, 160, "shoulder"))
            add(hinge(f"shoulder_z_{side}", (s, 0, 0), -90, 90, "shoulder"))
        add(inertial_down(upper, 0.436 * UPPER_ARM))
        add(f'<geom type="capsule" size="0.045" fromto="0 0 0 0 0 {-UPPER_ARM:.4g}"/>')
        add(f'<body name="forearm_{side}" pos="0 0 {-UPPER_ARM:.4g}">')
        if planar:
            add(hinge(f"elbow_{side}", (0, -1, 0), 0, 120, "elbow"))
            fh = Seg("forearm_hand", FOREARM, 0.04)
            add(inertial_down(fh, 0.682 * FOREARM))
            add(f'<geom type="capsule" size="0.04" fromto="0 0 0 0 0 {-FOREARM:.4g}"/>')
            add(w.contact_geom(f"hand_{side}_c", f'<geom type="sphere" size="0.045" pos="0 0 {-(FOREARM + 0.08):.4g}"/>'))
        else:
            add(hinge(f"elbow_y_{side}", (0, -1, 0), 0, 120, "elbow"))
            add(hinge(f"elbow_x_{side}", (0, 0, s), -90, 40, "elbow"))
            add(inertial_down(Seg("forearm", FOREARM, 0.04), 0.43 * FOREARM))
            add(f'<geom type="capsule" size="0.04" fromto="0 0 0 0 0 {-FOREARM:.4g}"/>')
            add(f'<body name="hand_{side}" pos="0 0 {-FOREARM:.4g}">')
            add(hinge(f"wrist_z_{side}", (0, -1, 0), -90, 90, "wrist"))
            add(hinge(f"wrist_y_{side}", (s, 0, 0), -45, 45, "wrist"))
            add(inertial_down(Seg("hand", HAND, 0.04), 0.506 * HAND))
            add(w.contact_geom(f"hand_{side}_c", f'<geom type="sphere" size="0.045" pos="0 0 {-HAND * 0.5:.4g}"/>'))
            add('</body>')
        add('</body></body>')
    add('</body>')  # torso

    for side in ("l", "r"):
        s = side_sign(side)
        thigh = Seg("thigh", THIGH, 0.07)
        shank = Seg("shank", SHANK, 0.055)
        foot = Seg("foot", FOOT, 0.04)
        add(f'<body name="thigh_{side}" pos="0 {s * HIP_HALF_WIDTH:.4g} {-HIP_BELOW_PELVIS}">')
        if planar:
            add(hinge(f"hip_{side}", (0, 1, 0), -165, 45, "hip"))
        else:
            add(hinge(f"hip_x_{side}", (0, 1, 0), -165, 45, "hip"))
            add(hinge(f"hip_y_{side}", (-s, 0, 0), -120, 20, "hip"))
            add(hinge(f"hip_z_{side}", (0, 0, s), -20, 20, "hip"))
        add(inertial_down(thigh, 0.433 * THIGH))
        add(w.contact_geom(f"thigh_{side}_c", f'<geom type="capsule" size="0.07" fromto="0 0 -0.05 0 0 {-(THIGH - 0.08):.4g}"/>'))
        add(f'<body name="shank_{side}" pos="0 0 {-THIGH:.4g}">')
        add(hinge(f"knee_{side}" if planar else f"knee_x_{side}", (0, 1, 0), 0, 165, "knee"))
        add(inertial_down(shank, 0.433 * SHANK))
        add(w.contact_geom(f"knee_{side}_c", '<geom type="sphere" size="0.055" pos="0.03 0 0"/>'))
        add(f'<geom type="capsule" size="0.05" fromto="0 0 -0.05 0 0 {-SHANK:.4g}"/>')
        add(f'<body name="foot_{side}" pos="0 0 {-SHANK:.4g}">')
        if planar:
            add(hinge(f"ankle_{side}", (0, 1, 0), -45, 50, "ankle"))
        else:
            add(hinge(f"ankle_x_{side}", (0, 1, 0), -45, 50, "ankle"))
            add(hinge(f"ankle_z_{side}", (0, 0, s), -2, 35, "ankle"))
        it, il = foot.inertia()
        add(f'<inertial pos="{0.5 * FOOT - 0.06:.4g} 0 {-ANKLE_HEIGHT * 0.6:.4g}" mass="{foot.mass():.6g}" diaginertia="{fmt(il * 2, it, it)}"/>')
        add(f'<geom type="capsule" size="0.035" fromto="-0.03 0 -0.035 {FOOT - 0.08:.4g} 0 -0.045"/>')
        hz, tz, tx = -(ANKLE_HEIGHT - 0.03), -(ANKLE_HEIGHT - 0.02), FOOT - 0.08
        # Heel and toe are short lateral capsules: each foot rests on 4 points,
        # so it cannot roll about its long axis.
        add(w.contact_geom(f"heel_{side}_c", f'<geom type="capsule" size="0.03" fromto="-0.03 -0.025 {hz:.4g} -0.03 0.025 {hz:.4g}"/>'))
        add(w.contact_geom(f"toe_{side}_c", f'<geom type="capsule" size="0.02" fromto="{tx:.4g} -0.04 {tz:.4g} {tx:.4g} 0.04 {tz:.4g}"/>'))
        add('</body></body></body>')
    add('</body>')  # pelvis
    return render(w, body)


def render(w: Writer, body: list[str]) -> str:
    name = "planar" if w.planar else "skeleton"
    dof = 16 if w.planar else 37
    cone_why = "" if w.planar else " (isotropic: a pyramid's friction depends on the heading)"
    pairs = "\n    ".join(f'<pair geom1="floor" geom2="{g}"/>' for g in w.pairs)
    motors = "\n    ".join(
        f'<motor name="{j}" joint="{j}" ctrlrange="{-t} {t}"/>' for j, t in w.actuated)
    points = "\n    ".join(f'<framepos name="{site}" objtype="site" objname="{site}"/>'
                            for site in w.sites)
    indent = "    "
    bodies = "\n".join(indent + line for line in body)
    title = ("the paper's planar 'Terminator' robot: 16 DOF in the sagittal (x-z) plane"
             if w.planar else "the paper's 3D skeleton: 37 DOF (free root + 31 hinges)")
    return f"""<!--
  mjx-compose model `{name}`: {title}.
  Generated by models/generate.py; edit that file, not this one.

  Mass {TOTAL_MASS} kg in total, H = {H} m. Segment masses, centres of mass and radii of
  gyration from Winter (2009), Table 4.1; lengths from Winter Fig. 4.1 (see generate.py).
  Frames: z up, the figure faces +x, its left is +y; all angles 0 when upright with
  arms hanging. Joint names keep the paper's axis letters: x is flexion/extension
  (about the lateral axis, the planar robot's only axis), z twist about the vertical
  axis for the trunk and neck, y sideways bending about the forward axis; for the arms
  the paper's y is flexion and z abduction, elbow x pronation. Left/right axes are
  mirrored so a range means the same anatomical motion on both sides.

  Joint ranges (`range`, written in radians: MuJoCo does not convert the range of an
  unlimited joint from degrees) are the paper's. They are not MuJoCo limit
  constraints (limited="false"): mjx_compose.physics applies the paper's exponential
  springs, tau = -{SPRING_SCALE} N m * (exp({SPRING_RATE} / deg * v) - 1) for a violation
  of v degrees past a limit, v capped at {SPRING_MAX_VIOLATION_DEG} deg (so at most
  {SPRING_SCALE * (math.exp(SPRING_RATE * SPRING_MAX_VIOLATION_DEG) - 1):.0f} N m), plus the limit damping in physics.py.
  Torque limits (N m) are the motors' ctrlrange; PD torques are clipped to them.
{SOLVER_NOTE.format(cone=CONE[w.planar], cone_why=cone_why, ls=LS_ITERATIONS[w.planar])}
-->
<mujoco model="{name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  {option(w.planar)}
  <size memory="4M"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default>
    <default class="figure">
      <geom contype="0" conaffinity="0" rgba="0.75 0.6 0.45 1" group="1"/>
      <default class="actuated">
        <joint type="hinge" limited="false" armature="0.05" damping="1"/>
      </default>
      <default class="root">
        <joint limited="false" armature="0" damping="0"/>
      </default>
      <default class="contact">
        <geom rgba="0.3 0.4 0.8 1" group="2"/>
      </default>
    </default>
    <pair condim="3" friction="0.6 0.6 0.005 0.0001 0.0001"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .2 .3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.1" material="grid" contype="0" conaffinity="0"/>
{bodies}
  </worldbody>
  <contact>
    {pairs}
  </contact>
  <actuator>
    {motors}
  </actuator>
  <sensor>
    <subtreecom name="com_pos" body="pelvis"/>
    <subtreelinvel name="com_vel" body="pelvis"/>
    <framepos name="pelvis_pos" objtype="body" objname="pelvis"/>
    <framelinvel name="pelvis_vel" objtype="body" objname="pelvis"/>
    <framexaxis name="pelvis_facing" objtype="xbody" objname="pelvis"/>
    <framezaxis name="pelvis_up" objtype="xbody" objname="pelvis"/>
    {points}
  </sensor>
</mujoco>
<!-- {dof} degrees of freedom -->
"""


def main() -> None:
    here = pathlib.Path(__file__).resolve().parent
    for planar, name in ((True, "planar"), (False, "skeleton")):
        (here / f"{name}.xml").write_text(build(planar))
        print(f"wrote {here / (name + '.xml')}")


if __name__ == "__main__":
    main()
