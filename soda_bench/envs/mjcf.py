"""Layout -> MJCF: the robot of ``assets/robot.xml`` plus walls, beams, goal marker and camera."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from .config import (
    BEAM_HEIGHT,
    BEAM_START_DEG,
    BEAM_STEP_DEG,
    MAX_RANGE,
    NUM_BEAMS,
    WALL_BORDER,
    WALL_HEIGHT,
)
from .layouts import ASSETS_DIR, Layout

ROBOT_XML = ASSETS_DIR / "robot.xml"
# MuJoCo's compiler refuses a camera fovy >= 180 even for an orthographic camera, whose fovy
# is the view's height in metres: the MJCF caps it and fit_top_camera sets the true one on the
# compiled model, so a maze taller than ~175 m (a 180 x 180 grid of 1 m cells) still builds.
_MJCF_MAX_FOVY = 179.0
TOP_CAMERA_HEIGHT = 10.0  # m above the floor
# The geared drive (MazeConfig.physics_drive): the inertia a gearbox reflects onto each wheel
# (a rotor of about 3e-6 kg m^2 behind an 80:1 gear), 125 times the wheel's own. The direct
# wheel's servo (kv 0.3 on 1.6e-4 kg m^2: 0.5 ms) is far stiffer than any affordable MuJoCo
# step and slips the wheel at every speed change; behind this inertia the drive's time
# constant is about 70 ms and the step converges (docs/physics.md, "The geared drive").
GEARED_ARMATURE = 0.02  # kg m^2


def beam_angles() -> list[float]:
    """Beam directions (rad) relative to the heading, in beam order (right to left)."""
    return [math.radians(BEAM_START_DEG + i * BEAM_STEP_DEG) for i in range(NUM_BEAMS)]


def _fmt(*values: float) -> str:
    # Shortest round-trip repr: MuJoCo parses back the very doubles the analytic caster uses.
    return " ".join(repr(float(v)) for v in values)


def wall_geoms(layout: Layout) -> np.ndarray:
    """The wall boxes (n, 4) as the MJCF writes them and MuJoCo holds them: centre ``cx, cy``
    and half-sizes ``hx, hy``. The analytic caster and collision test use these very numbers."""
    out = []
    for r in layout.wall_rects(WALL_BORDER):
        out.append(((r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, (r.x1 - r.x0) / 2, (r.y1 - r.y0) / 2))
    return np.array(out, dtype=np.float64)


def wall_boxes(layout: Layout) -> np.ndarray:
    """The wall boxes (n, 4) as extents ``x0, y0, x1, y1`` (centre -+ half-size)."""
    cx, cy, hx, hy = wall_geoms(layout).T
    return np.stack([cx - hx, cy - hy, cx + hx, cy + hy], 1)


def top_camera_fovy(layout: Layout) -> float:
    """The top camera's view height (m) that frames the maze and its frame at 4:3."""
    w, h = layout.width + 2 * WALL_BORDER, layout.height + 2 * WALL_BORDER
    return max(h, w * 3 / 4) * 1.02


def fit_top_camera(model: mujoco.MjModel, layout: Layout) -> None:
    """Give a compiled model of ``layout`` the top camera's true view height (the MJCF caps
    it below 180) and, for a big maze, a near clipping plane that keeps the maze in view.

    MuJoCo puts the near plane at ``znear`` times the model's extent, which grows with the
    maze (about twice its longer side): beyond ~500 m the plane would lie lower than the
    camera's 10 m height and cut the maze away, so past a 1 m distance it is held at 1 m. The
    far plane (``zfar`` times the extent) also sizes the drawn floor and keeps growing. The
    shipped mazes (extents below 20 m) keep robot.xml's planes.
    """
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
    model.cam_fovy[cam] = top_camera_fovy(layout)
    extent = float(model.stat.extent)
    if model.vis.map.znear * extent > 1.0:
        model.vis.map.znear = 1.0 / extent  # 1 m below the camera


def compile_model(
    layout: Layout, *, drive: str = "direct", beams: bool = True, chassis_pos: bool = False
) -> mujoco.MjModel:
    """The compiled MuJoCo model of ``layout`` (:func:`build_mjcf`, then
    :func:`fit_top_camera`)."""
    xml = build_mjcf(layout, drive=drive, beams=beams, chassis_pos=chassis_pos)
    model = mujoco.MjModel.from_xml_string(xml)
    fit_top_camera(model, layout)
    return model


def _gear_wheels(root: ET.Element, robot: ET.Element) -> None:
    """The geared drive: each wheel joint carries :data:`GEARED_ARMATURE`, and each wheel
    touches the floor at one point (a sphere of the wheel's radius, hidden like the chassis;
    the cylinder stays as its look). One contact a wheel instead of a cylinder's two: 10
    constraint rows a substep instead of 18, and no scrub across the tread to stiffen a turn.

    The constraint solver starts every substep cold (no warm start): a state is then its
    qpos, qvel and clock alone, so ``mujoco.rollout`` (which returns no warm start) steps N
    robots exactly as N sims do (the physics vector env), and a substep is no dearer (Newton
    needs 1.6 iterations instead of 1.2, and skips comparing the warm start)."""
    option = root.find("option")
    assert option is not None  # robot.xml sets the timestep and integrator
    ET.SubElement(option, "flag", warmstart="disable")
    wheel = root.find("default/default[@class='wheel']/geom")
    assert wheel is not None  # robot.xml's wheel class
    radius = wheel.get("size", "").split()[0]
    for side in ("left", "right"):
        body = robot.find(f"body[@name='wheel_{side}']")
        assert body is not None  # robot.xml has both wheels
        joint, geom = body.find("joint"), body.find("geom")
        assert joint is not None and geom is not None
        joint.set("armature", _fmt(GEARED_ARMATURE))
        ET.SubElement(
            body, "geom", name=f"wheel_{side}_look", attrib={"class": "wheel"},
            contype="0", conaffinity="0", mass="0",
        )  # fmt: skip
        geom.attrib.update(type="sphere", size=radius, euler="0 0 0", group="3")


def build_mjcf(
    layout: Layout, *, drive: str = "direct", beams: bool = True, chassis_pos: bool = False
) -> str:
    """The complete MJCF model of ``layout`` as an XML string, with the physics robot's
    wheel ``drive`` (``"direct"``, robot.xml as it is, or ``"geared"``: :func:`_gear_wheels`)
    and, unless ``beams`` is False, the 180 beam sites and their rangefinders. A physics sim
    that casts analytically steps a model without them: MuJoCo places every site at every
    substep, and the 180 beams' sites cost more than the rest of the kinematics. With
    ``chassis_pos`` a last sensor reads the chassis geom's centre: ``mujoco.rollout`` returns
    it for every substep (the physics vector env's contact verdict), as MuJoCo placed it.

    The top camera's fovy is capped below 180 (MuJoCo's limit): a model compiled from this
    text alone frames at most ~175 m of a bigger maze; :func:`compile_model` fits it.
    """
    root = ET.parse(ROBOT_XML).getroot()
    # Any text may name a layout; a model name is kept to characters every XML parser takes.
    root.set("model", "soda_" + re.sub(r"[^A-Za-z0-9_.-]", "_", layout.name))
    world = root.find("worldbody")
    assert world is not None  # robot.xml has one
    robot = world.find("body[@name='robot']")
    assert robot is not None  # robot.xml has it
    robot.set("pos", _fmt(*layout.start[:2], 0.0))
    if drive == "geared":
        _gear_wheels(root, robot)
    elif drive != "direct":
        raise ValueError(f"drive={drive!r} is not allowed; use 'direct' or 'geared'")

    # Walls: static boxes on contact channel 2 (the chassis' channel), never the floor's.
    for i, (cx, cy, hx, hy) in enumerate(wall_geoms(layout)):
        ET.SubElement(
            world,
            "geom",
            name=f"wall{i}",
            type="box",
            pos=_fmt(cx, cy, WALL_HEIGHT / 2),
            size=_fmt(hx, hy, WALL_HEIGHT / 2),
            contype="2",
            conaffinity="2",
            rgba="0.45 0.42 0.38 1",
        )
    # The goal marker lies flat on the floor, below the beams, and touches nothing.
    ET.SubElement(
        world,
        "geom",
        name="goal",
        type="cylinder",
        pos=_fmt(*layout.goal, 0.001),
        size=_fmt(layout.goal_radius, 0.001),
        contype="0",
        conaffinity="0",
        rgba="0.2 0.8 0.3 0.6",
    )
    # A top-down orthographic camera that frames the whole maze.
    ET.SubElement(
        world,
        "camera",
        name="top",
        pos=_fmt(layout.width / 2, layout.height / 2, TOP_CAMERA_HEIGHT),
        xyaxes="1 0 0 0 1 0",
        projection="orthographic",
        fovy=_fmt(min(top_camera_fovy(layout), _MJCF_MAX_FOVY)),
    )

    # One site per beam at the robot centre; a rangefinder casts along the site's +z axis and
    # ignores the geoms of the site's own body (the chassis).
    sensor = root.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(root, "sensor")
    for i, a in enumerate(beam_angles() if beams else []):
        ET.SubElement(
            robot,
            "site",
            name=f"beam{i}",
            pos=_fmt(0, 0, BEAM_HEIGHT),
            zaxis=_fmt(math.cos(a), math.sin(a), 0),
            size="0.005",
            group="4",
        )
        ET.SubElement(
            sensor, "rangefinder", name=f"range{i}", site=f"beam{i}", cutoff=_fmt(MAX_RANGE)
        )
    if chassis_pos:
        ET.SubElement(sensor, "framepos", name="chassis_pos", objtype="geom", objname="chassis")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
