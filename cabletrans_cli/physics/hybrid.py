"""The hybrid backend: the team in MuJoCo, with ground contact, slack cables and collisions.

The model (built from the config as MJCF text, `mjcf`):
- every robot a free body with its mass and diagonal inertia, a box for contact
  (model.CONTACT_HALF_SIZE); the payload a free body, a sphere of payload.radius (a rigid
  payload: every point within payload.radius of the hull of its centre and attachment points,
  `payload_shape`);
- each cable a spatial tendon from the robot's centre to the payload's with a length limit at
  its length: no force while it is shorter (slack), a one-sided constraint when it is taut,
  stiff enough that it stretches by micrometres under the team's loads;
- the ground a plane at ground.height with MuJoCo's default friction (none without a ground);
  every body collides with every other and with the ground; cables collide with nothing;
- four actuators per robot on a site at its centre: thrust along the body's z axis and the
  three body torques. Motor forces are first clipped to [0, max] and turned into that wrench
  (model.wrench); a motor lag (config.motors.time_constant) is the actuators' exact first-order
  filter, which equals the lag of each motor since the mixer is linear.
Semi-implicit Euler at physics_step, as the taut model. Quaternions are (x, y, z, w) here and
(w, x, y, z) in MuJoCo. A control tick's steps run in one C call (firmware/host/mujoco_step.c:
limits and mixer, MuJoCo's own mj_step, and the state, forces and tensions read back); each
cable's tension is its tendon's limit force, a sensor of the model.
"""

from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.firmware.native import ffi, lib
from cabletrans_cli.model import CONTACT_HALF_SIZE, MotorForces, RobotModel
from cabletrans_cli.physics.state import Forces, State
from cabletrans_cli.state import payload_from_values, robots_from_values
from cabletrans_cli.vec3 import Vec

GROUND = "ground"
PAYLOAD = "payload"
CABLE_TIME_CONSTANT_STEPS = 2.0  # a taut cable's constraint settles in this many physics steps


class HybridTeam:
    def __init__(self, config: TeamConfig):
        self.config = config
        self.names = config.robot_names
        self.robot_models: list[RobotModel] = [r.model for r in config.robots]
        self.has_payload = config.payload is not None
        self.rigid = config.has_rigid_payload
        self.model = mujoco.MjModel.from_xml_string(mjcf(config))
        self.data = mujoco.MjData(self.model)
        m = self.model
        n = len(self.names)
        self._robot_bodies = [m.body(_body(k)).id for k in range(n)]
        self._qpos = [int(m.jnt_qposadr[m.body_jntadr[b]]) for b in self._robot_bodies]
        self._qvel = [int(m.jnt_dofadr[m.body_jntadr[b]]) for b in self._robot_bodies]
        if self.has_payload:
            body = m.body(PAYLOAD).id
            self._payload_qpos = int(m.jnt_qposadr[m.body_jntadr[body]])
            self._payload_qvel = int(m.jnt_dofadr[m.body_jntadr[body]])
        self._timestep = float(m.opt.timestep)
        # body id -> the name events and the scene use: the robot's, "payload", "ground"
        self._body_names = {b: name for b, name in zip(self._robot_bodies, self.names)}
        self._body_names[0] = GROUND
        if self.has_payload:
            self._body_names[m.body(PAYLOAD).id] = PAYLOAD
        self._last: State | None = None
        self._touching: tuple = ((), ())  # (contact counts, the pairs touching): one step's cache
        self._lag = config.motors.time_constant > 0.0
        self._pairs = [names for names, _ in contact_pairs(config)]  # in the order of their sensors
        self.native, self._keep = self._native_step(n)
        self._commands = ffi.new("double[]", 4 * n)
        self._row_length = self.native.state_size + 8 * n + self.native.cables + len(self._pairs)  # CT_MUJOCO_ROW
        # where the row holds each robot's forces, the tensions, the contacts (after the state)
        self._force_rows = range(self.native.state_size, self.native.state_size + 8 * n, 8)
        self._tensions_row = self.native.state_size + 8 * n
        self._contacts_row = self._tensions_row + self.native.cables
        self.row = ffi.new("double[]", self._row_length)
        self.core = ffi.new("ct_physics *", {  # the fast path's view of it (fast_forward)
            "n": n, "state_size": self.native.state_size, "cables": self.native.cables, "pairs": len(self._pairs),
            "row_size": self._row_length, "step": ffi.addressof(lib, "ct_mujoco_physics_step"), "model": self.native})

    def _native_step(self, n: int):
        """The C side of a step (firmware/host/mujoco_step.h): MuJoCo's arrays and every robot's
        mixer, and the buffers it points into (kept alive with it)."""
        m, d = self.model, self.data
        nq = m.nq
        # where each value of the State lives in qpos, or nq + its place in qvel, in the State's
        # order: per robot position, velocity, attitude (x, y, z, w; MuJoCo's is w, x, y, z) and
        # body rate, then the payload's position and velocity (a rigid one's: and its attitude
        # and body rate)
        gather = [i for a, b in zip(self._qpos, self._qvel)
                  for i in (a, a + 1, a + 2, nq + b, nq + b + 1, nq + b + 2, a + 4, a + 5, a + 6, a + 3,
                            nq + b + 3, nq + b + 4, nq + b + 5)]
        if self.has_payload:
            a, b = self._payload_qpos, nq + self._payload_qvel
            gather += [a, a + 1, a + 2, b, b + 1, b + 2]
            if self.rigid:
                gather += [a + 4, a + 5, a + 6, a + 3, b + 3, b + 4, b + 5]
        mixers = [_mixer(model) for model in self.robot_models]
        keep = {
            "gather": ffi.new("int[]", gather),
            "mixer": ffi.new("double[]", [x for mix in mixers for x in mix.ravel().tolist()]),
            "unmixer": ffi.new("double[]", [x for mix in mixers for x in np.linalg.inv(mix).ravel().tolist()]),
            "max_force": ffi.new("double[]", [model.max_motor_force for model in self.robot_models]),
        }
        s = ffi.new("ct_mujoco *")
        s.n, s.state_size, s.cables, s.lag = n, len(gather), n if self.has_payload else 0, int(self._lag)
        s.pairs = len(self._pairs)
        s.step = ffi.cast("ct_mj_step", _mj_step_address())
        s.model, s.data = ffi.cast("void *", m._address), ffi.cast("void *", d._address)  # the C structs
        s.nq = nq
        s.qpos, s.qvel, s.ctrl = _pointer(d.qpos), _pointer(d.qvel), _pointer(d.ctrl)
        s.act = _pointer(d.act) if self._lag else ffi.NULL
        s.tensions = _pointer(d.sensordata) if self.has_payload else ffi.NULL
        s.contacts = _pointer(d.sensordata[s.cables :])
        s.gather, s.mixer, s.unmixer, s.max_force = keep["gather"], keep["mixer"], keep["unmixer"], keep["max_force"]
        return s, keep

    @classmethod
    def from_config(cls, config: TeamConfig) -> tuple["HybridTeam", State]:
        team = cls(config)
        d = team.data
        for r, adr in zip(config.robots, team._qpos):
            d.qpos[adr : adr + 3] = r.start_position
            d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        if team.has_payload:
            p = config.payload
            adr = team._payload_qpos
            d.qpos[adr : adr + 3] = p.position
            d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
            d.qvel[team._payload_qvel : team._payload_qvel + 3] = p.velocity
            if p.rigid is not None:
                x, y, z, w = p.rigid.attitude
                d.qpos[adr + 3 : adr + 7] = (w, x, y, z)
                d.qvel[team._payload_qvel + 3 : team._payload_qvel + 6] = p.rigid.body_rate  # body frame
            for r, dof in zip(config.robots, team._qvel):
                if _taut(r.start_position, p.position, r.cable.length):  # hanging: moving with it
                    d.qvel[dof : dof + 3] = p.velocity
        mujoco.mj_forward(team.model, d)
        lib.ct_mujoco_read(team.native, team.row)
        state, _ = team.read()
        return team, state

    def step(self, state: State, motor_commands: Sequence[MotorForces], dt: float, substeps: int = 1
             ) -> tuple[State, Forces]:
        """Advance by substeps * dt with the motor commands held. The team's state lives in
        MuJoCo: `state` must be the one this backend last returned."""
        if state is not self._last:
            raise ValueError("the hybrid physics steps from the state it returned last")
        if abs(dt - self._timestep) > 1e-12:
            raise ValueError(f"the hybrid physics steps {self._timestep} s at a time")
        self._commands[0 : len(self._commands)] = [f for forces in motor_commands for f in forces]
        lib.ct_mujoco_step(self.native, self._commands, substeps, self.row)
        return self.read()

    def ground_forces(self) -> dict[str, float]:
        """N: the ground's normal force on each body touching it now."""
        d, m = self.data, self.model
        out: dict[str, float] = {}
        wrench = np.zeros(6)
        for k in range(d.ncon):
            g1, g2 = d.contact.geom[k].tolist()
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            if 0 not in (b1, b2):
                continue
            mujoco.mj_contactForce(m, d, k, wrench)
            body = self._body_names[b2 if b1 == 0 else b1]
            out[body] = out.get(body, 0.0) + float(wrench[0])  # along the contact normal
        return out

    def hold(self, state: State, dt: float) -> State:
        """dt passes and nothing moves (the SITL's stand, a frozen team)."""
        self.data.time += dt
        self._last = state._replace(t=self.data.time)
        return self._last

    # -- reading the simulation -----------------------------------------------------------

    def read_after(self, steps: int) -> tuple[State, Forces]:
        """The state and forces after `steps` physics steps taken in C from outside
        (fast_forward): MuJoCo keeps its own clock."""
        return self.read()

    def read(self) -> tuple[State, Forces]:
        """The state and the last step's forces, from the row the C side filled; the state
        is the one to step from."""
        # unpacked to plain floats: small vectors are faster so than as numpy arrays
        self._last, forces = self.decode(ffi.unpack(self.row, self._row_length), self.data.time)
        return self._last, forces

    def decode(self, x: list[float], t: float) -> tuple[State, Forces]:
        """The state at time t (s) and the last step's forces from a row's values."""
        n = len(self.names)
        robots = robots_from_values(x, n)
        payload = payload_from_values(x, 13 * n, self.rigid) if self.has_payload else None
        k, end = self.native.state_size, self._tensions_row
        produced = tuple([(x[j + 4], x[j + 5], x[j + 6], x[j + 7]) for j in self._force_rows])
        forces = Forces(
            tuple(x[k:end:8]),
            tuple([(x[j + 1], x[j + 2], x[j + 3]) for j in self._force_rows]),
            tuple(x[end : self._contacts_row]),
            None,
            produced,
            self._contacts(x[self._contacts_row :]),
        )
        # ideal motors produce what they are commanded (within their limits): State.motors None
        return State(t, robots, payload, None, None, produced if self._lag else None), forces

    def _contacts(self, counts: list[float]) -> tuple[tuple[str, str], ...]:
        """The pairs of bodies in contact, each sorted, in sorted order; counts: each pair's
        contacts, from its sensor."""
        if counts != self._touching[0]:  # mostly the same contacts step after step
            self._touching = (counts, tuple([pair for pair, count in zip(self._pairs, counts) if count > 0.0]))
        return self._touching[1]


def _pointer(array: np.ndarray):
    """A C pointer to the data of one of MuJoCo's arrays (fixed for the life of its MjData)."""
    return ffi.cast("double *", array.ctypes.data)


@functools.lru_cache(maxsize=None)
def _mj_step_address() -> int:
    """MuJoCo's mj_step, from the library the mujoco package has loaded."""
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        for path in sorted(folder.glob(pattern)):
            return ctypes.cast(ctypes.CDLL(str(path)).mj_step, ctypes.c_void_p).value
    raise RuntimeError(f"MuJoCo's library is not in {folder}")


def _taut(robot: Vec, payload: Vec, length: float) -> bool:
    return math.dist(robot, payload) >= length - 1e-6


def _mixer(model: RobotModel) -> np.ndarray:
    """(4, 4): the robot's motor forces -> (thrust, body torques), its columns the wrench of
    each motor alone."""
    columns = [model.wrench(tuple(float(k == m) for k in range(4))) for m in range(4)]
    return np.array([(thrust, *torque) for thrust, torque in columns]).T


def _body(index: int) -> str:
    return f"robot{index}"  # MuJoCo's names for the robots, whatever the spec calls them


def contact_pairs(config: TeamConfig) -> list[tuple[tuple[str, str], tuple[str, str]]]:
    """Every pair of bodies that can touch, as the pair of names events use (each sorted, in
    sorted order) and the pair of MJCF attributes its contact sensor matches them by."""
    bodies = [(name, f'body{{}}="{_body(k)}"') for k, name in enumerate(config.robot_names)]
    if config.payload is not None:
        bodies.append((PAYLOAD, f'body{{}}="{PAYLOAD}"'))
    if config.ground_height is not None:
        bodies.append((GROUND, f'geom{{}}="{GROUND}"'))
    pairs = []
    for i, (a, match_a) in enumerate(bodies):
        for b, match_b in bodies[i + 1 :]:
            (first, m1), (second, m2) = sorted(((a, match_a), (b, match_b)))
            pairs.append(((first, second), (m1.format(1), m2.format(2))))
    return sorted(pairs)


def mjcf(config: TeamConfig) -> str:
    """The MuJoCo model of the config's team (MJCF XML)."""
    dt = config.physics_step
    tau = config.motors.time_constant
    hx, hy, hz = CONTACT_HALF_SIZE
    bodies, actuators, tendons, sensors, assets = [], [], [], [], []
    dyn = f'dyntype="filterexact" dynprm="{tau!r}"' if tau > 0.0 else ""
    for r in config.robots:
        m, name = r.model, _body(r.index)
        jx, jy, jz = m.inertia
        bodies.append(
            f'<body name="{name}"><freejoint/>'
            f'<inertial pos="0 0 0" mass="{m.mass!r}" diaginertia="{jx!r} {jy!r} {jz!r}"/>'
            f'<geom type="box" size="{hx!r} {hy!r} {hz!r}" mass="0"/>'
            f'<site name="{name}"/></body>'
        )
        for gear in ("0 0 1 0 0 0", "0 0 0 1 0 0", "0 0 0 0 1 0", "0 0 0 0 0 1"):
            actuators.append(f'<general site="{name}" gear="{gear}" {dyn}/>')
    if config.payload is not None:
        p = config.payload
        inertia = (0.4 * p.mass * p.radius**2,) * 3  # a solid sphere
        # a rigid payload's cables meet it at their attachment points (sites in its frame)
        ends = [PAYLOAD] * len(config.robots)
        sites = f'<site name="{PAYLOAD}"/>'
        if p.rigid is not None:
            inertia = (p.rigid.inertia[0], p.rigid.inertia[4], p.rigid.inertia[8])
            ends = [f"{PAYLOAD}{r.index}" for r in config.robots]
            sites += "".join(f'<site name="{end}" pos="{r.attachment[0]!r} {r.attachment[1]!r} {r.attachment[2]!r}"/>'
                             for end, r in zip(ends, config.robots))
        shape = f'<geom type="sphere" size="{p.radius!r}" mass="0"/>'
        if p.rigid is not None:
            mesh, shape = payload_shape([r.attachment for r in config.robots], p.radius)
            assets += [mesh] if mesh else []
        bodies.append(
            f'<body name="{PAYLOAD}"><freejoint/>'
            f'<inertial pos="0 0 0" mass="{p.mass!r}" diaginertia="{inertia[0]!r} {inertia[1]!r} {inertia[2]!r}"/>'
            f'{shape}{sites}</body>'
        )
        stiffness = CABLE_TIME_CONSTANT_STEPS * dt
        for r, end in zip(config.robots, ends):
            tendons.append(
                f'<spatial name="cable{r.index}" limited="true" range="0 {r.cable.length!r}" solreflimit="{stiffness!r} 1">'
                f'<site site="{_body(r.index)}"/><site site="{end}"/></spatial>'
            )
            sensors.append(f'<tendonlimitfrc tendon="cable{r.index}"/>')  # its tension, N
    ground = ""
    if config.ground_height is not None:
        ground = f'<geom name="{GROUND}" type="plane" size="0 0 1" pos="0 0 {config.ground_height!r}"/>'
    for _, (a, b) in contact_pairs(config):
        sensors.append(f'<contact {a} {b} data="found"/>')  # how many contacts the pair has
    return (
        '<mujoco model="cabletrans">'
        f'<option timestep="{dt!r}" gravity="0 0 {-config.gravity!r}" integrator="Euler"/>'
        + (f'<asset>{"".join(assets)}</asset>' if assets else "")
        + f'<worldbody>{ground}{"".join(bodies)}</worldbody>'
        + (f'<tendon>{"".join(tendons)}</tendon>' if tendons else "")
        + (f'<sensor>{"".join(sensors)}</sensor>' if sensors else "")
        + f'<actuator>{"".join(actuators)}</actuator>'
        "</mujoco>"
    )


def payload_shape(attachments: Sequence[Vec], radius: float) -> tuple[str, str]:
    """(an MJCF mesh asset or "", the geoms) of a rigid payload's contact shape, in its body
    frame: every point within `radius` of the convex hull of its centre and its attachment
    points. A single point is a sphere; points on a line (a bar) a capsule; points in a plane
    (a plate) exactly: the prism of their hull `radius` thick on either side, with a capsule
    along each edge of the hull for its rim; points spanning space: the hull of each point
    moved `radius` along 26 directions (the cube's faces, edges and corners), which reaches at
    least 0.88 `radius` beyond the hull in every direction."""
    points = np.array([(0.0, 0.0, 0.0), *attachments], dtype=float)
    spread = points - points.mean(axis=0)
    _, sizes, axes = np.linalg.svd(spread)
    scale = max(float(np.abs(points).max()), radius)
    flat = sizes <= 1e-9 * scale * math.sqrt(len(points))  # directions the points do not span
    r = repr(float(radius))

    def capsule(a, b) -> str:
        return (f'<geom type="capsule" fromto="{_xyz(a)} {_xyz(b)}" size="{r}" mass="0"/>'
                if np.linalg.norm(b - a) > 1e-9 * scale else f'<geom type="sphere" pos="{_xyz(a)}" size="{r}" mass="0"/>')

    def mesh(vertices) -> tuple[str, str]:
        text = " ".join(_xyz(x) for x in vertices)
        return (f'<mesh name="{PAYLOAD}" vertex="{text}"/>', f'<geom type="mesh" mesh="{PAYLOAD}" mass="0"/>')

    spanned = int((~flat).sum())
    if spanned == 0:
        return "", capsule(points[0], points[0])
    if spanned == 1:
        along = spread @ axes[0]
        return "", capsule(points[int(along.argmin())], points[int(along.argmax())])
    if spanned == 2:
        corners = points[_hull_2d(spread @ axes[0], spread @ axes[1])]
        normal = radius * axes[2]
        asset, prism = mesh([*(corners + normal), *(corners - normal)])
        rim = "".join(capsule(a, b) for a, b in zip(corners, np.roll(corners, -1, axis=0)))
        return asset, prism + rim
    steps = (-1.0, 0.0, 1.0)
    directions = [np.array(d) / np.linalg.norm(d) for d in
                  ((i, j, k) for i in steps for j in steps for k in steps) if any(d)]
    return mesh([p + radius * d for p in points for d in directions])


def _hull_2d(x: np.ndarray, y: np.ndarray) -> list[int]:
    """The indices of the convex hull's corners of the points (x, y), counter-clockwise
    (Andrew's monotone chain)."""
    order = sorted(range(len(x)), key=lambda k: (x[k], y[k]))

    def turns_left(o: int, a: int, b: int) -> bool:
        return (x[a] - x[o]) * (y[b] - y[o]) - (y[a] - y[o]) * (x[b] - x[o]) > 0.0

    chains = []
    for sequence in (order, order[::-1]):
        chain: list[int] = []
        for k in sequence:
            while len(chain) >= 2 and not turns_left(chain[-2], chain[-1], k):
                chain.pop()
            chain.append(k)
        chains.append(chain[:-1])
    return chains[0] + chains[1]


def _xyz(point) -> str:
    return " ".join(repr(float(c)) for c in point)
