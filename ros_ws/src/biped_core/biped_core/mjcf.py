"""The robot as MuJoCo models (MJCF), generated from the parameter file at run time.

Every number comes from ``robot.yaml``: the geometry and masses (``robot``), the ground's
friction (``limits.mu``) and MuJoCo's own settings (``mujoco``). Two models:

* ``pinned_xml``: the model's own tree rooted at the stance foot, joint for joint as
  ``model._add_chain`` builds it for Pinocchio (q1 about -y, q2 about x, q3, q4 about -y, q5
  about x; the swing hip at +W with q6 about -x, q7 about y; q8 about y), with no contact:
  MuJoCo integrates single support, the impact stays the rigid map;
* ``free_xml``: a free-floating robot whose free joint is the torso's point mass, each leg a
  thigh with hip roll (about -x) then hip pitch (about y), a shin with the knee (about y) and
  a sphere foot whose lowest point is the foot point (the shin's end) when the shin stands
  upright, on a plane with MuJoCo's soft contact. The right leg is at -W/2 (the stance leg
  of the model's right-stance convention), the left at +W/2; the actuators are the physical
  joints in the order of ``model.PHYSICAL_JOINTS``.

Point masses are bodies' inertials with the tiny rotational inertia ``point_inertia`` (MuJoCo
needs one > 0); ``pinocchio_model`` builds the Pinocchio model with the same inertias, for
the conformance check.
"""
from __future__ import annotations

from .model import PHYSICAL_JOINTS
from .params import MujocoParams, Params, RobotParams

SIDES = ("right", "left")                 # the order of PHYSICAL_JOINTS' legs
LEG_JOINTS = ("hip_roll", "hip_pitch", "knee")
ACTUATED = PHYSICAL_JOINTS[:6]


def _num(v: float) -> str:
    return repr(float(v))


def _inertial(mass: float, inertia: float, pos=(0.0, 0.0, 0.0)) -> str:
    i = _num(inertia)
    return (f'<inertial pos="{" ".join(_num(p) for p in pos)}" mass="{_num(mass)}" '
            f'diaginertia="{i} {i} {i}"/>')


def pinned_xml(params: Params) -> str:
    """The pinned stance model: no contact, the model's own joints."""
    r, mj = params.robot, params.require_mujoco()
    inert = mj.point_inertia
    return f"""<mujoco model="biped_pinned">
  <compiler angle="radian"/>
  <option timestep="{_num(mj.pinned_timestep)}" gravity="0 0 {_num(-r.g)}"
          integrator="{mj.pinned_integrator}"><flag contact="disable"/></option>
  <worldbody>
    <body name="shin_st">
      <joint name="q1" axis="0 -1 0"/><joint name="q2" axis="1 0 0"/>
      {_inertial(r.m1, inert, (0, 0, r.L1 / 2))}
      <body name="thigh_st" pos="0 0 {_num(r.L1)}">
        <joint name="q3" axis="0 -1 0"/>
        {_inertial(r.m2, inert, (0, 0, r.L2 / 2))}
        <body name="pelvis" pos="0 0 {_num(r.L2)}">
          <joint name="q4" axis="0 -1 0"/><joint name="q5" axis="1 0 0"/>
          {_inertial(r.m3, inert, (0, r.W / 2, r.L3))}
          <body name="thigh_sw" pos="0 {_num(r.W)} 0">
            <joint name="q6" axis="-1 0 0"/><joint name="q7" axis="0 1 0"/>
            {_inertial(r.m2, inert, (0, 0, -r.L2 / 2))}
            <body name="shin_sw" pos="0 0 {_num(-r.L2)}">
              <joint name="q8" axis="0 1 0"/>
              {_inertial(r.m1, inert, (0, 0, -r.L1 / 2))}
              <site name="foot_sw" pos="0 0 {_num(-r.L1)}"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>{"".join(f'<motor name="u{j}" joint="q{j}"/>' for j in range(3, 9))}</actuator>
</mujoco>"""


def _contact(params: Params) -> str:
    mj = params.require_mujoco()
    return (f'condim="{mj.condim}" friction="{_num(params.limits.mu)} '
            f'{_num(mj.torsional_friction)} {_num(mj.rolling_friction)}" '
            f'solref="{" ".join(map(_num, mj.solref))}" '
            f'solimp="{" ".join(map(_num, mj.solimp))}"')


def _leg(side: str, y: float, r: RobotParams, mj: MujocoParams, contact: str) -> str:
    rad = mj.foot_radius
    return f"""
      <body name="{side}_thigh" pos="0 {_num(y)} {_num(-r.L3)}">
        <joint name="{side}_hip_roll" axis="-1 0 0"/>
        <joint name="{side}_hip_pitch" axis="0 1 0"/>
        {_inertial(r.m2, mj.point_inertia, (0, 0, -r.L2 / 2))}
        <body name="{side}_shin" pos="0 0 {_num(-r.L2)}">
          <joint name="{side}_knee" axis="0 1 0"/>
          {_inertial(r.m1, mj.point_inertia, (0, 0, -r.L1 / 2))}
          <geom name="{side}_foot" type="sphere" size="{_num(rad)}"
                pos="0 0 {_num(-(r.L1 - rad))}" {contact}/>
          <site name="{side}_foot" pos="0 0 {_num(-r.L1)}"/>
        </body>
      </body>"""


def free_xml(params: Params) -> str:
    """The free-floating robot on the ground, with MuJoCo's soft contact."""
    r, mj = params.robot, params.require_mujoco()
    contact = _contact(params)
    legs = "".join(_leg(side, y, r, mj, contact) for side, y in zip(SIDES, (-r.W / 2, r.W / 2)))
    motors = "".join(f'<motor name="{name}" joint="{name}"/>' for name in ACTUATED)
    return f"""<mujoco model="biped">
  <compiler angle="radian"/>
  <option timestep="{_num(mj.timestep)}" gravity="0 0 {_num(-r.g)}"
          integrator="{mj.integrator}" cone="elliptic" impratio="{_num(mj.impratio)}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" {contact}/>
    <body name="torso" pos="0 0 {_num(r.L1 + r.L2 + r.L3)}">
      <freejoint name="root"/>
      {_inertial(r.m3, mj.point_inertia)}{legs}
    </body>
  </worldbody>
  <actuator>{motors}</actuator>
</mujoco>"""


def pinocchio_model(params: Params):
    """The design model's Pinocchio tree with MuJoCo's point inertias on every mass: what the
    pinned engine must reproduce to rounding."""
    from .model import BipedModel
    return BipedModel(params.robot, point_inertia=params.require_mujoco().point_inertia)
