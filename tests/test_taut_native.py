"""The taut-cable model in C (physics.taut_native, firmware/host/taut_step.c) against its
Python reference (physics.taut): the same numbers for random states, with and without a
payload, ideal and lagging motors, and in closed loop."""

import numpy as np
import pytest
import yaml

from cabletrans_cli import sim
from cabletrans_cli.log import read_log
from cabletrans_cli.physics import taut_native
from cabletrans_cli.physics.taut import Team
from cabletrans_cli.physics.taut_native import NativeTeam
from cabletrans_cli.state import RobotState
from specs import config_of, team as payload_team

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def random_state(team: Team, rng: np.random.Generator):
    n = len(team.robots)
    if team.has_payload:
        directions = []
        for _ in range(n):
            q = rng.normal(size=3)
            q[2] = -abs(q[2]) - 0.3  # robot above the payload: q points down to it
            directions.append((q / np.linalg.norm(q)).tolist())
        state = team.initial_state(tuple(rng.normal(size=3).tolist()), tuple(rng.normal(size=3).tolist()), directions)
        rates = tuple(tuple(np.cross(rng.normal(size=3), q).tolist()) for q in state.cable_directions)
        state = state._replace(cable_rates=rates)
    else:
        state = team.initial_state(robot_positions=[tuple(rng.normal(size=3).tolist()) for _ in range(n)])
    robots = tuple(
        RobotState(r.position, tuple(rng.normal(size=3).tolist()) if not team.has_payload else r.velocity,
                   tuple((lambda a: (a / np.linalg.norm(a)).tolist())(rng.normal(size=4))), tuple(rng.normal(size=3).tolist()))
        for r in state.robots
    )
    return state._replace(robots=robots)


def flat(state, forces) -> list[float]:
    out = [c for r in state.robots for part in r for c in part]
    if state.payload is not None:
        out += [*state.payload.position, *state.payload.velocity]
        out += [c for q in state.cable_directions for c in q] + [c for w in state.cable_rates for c in w]
        out += [*forces.tensions, *forces.payload_acceleration]
    out += [*forces.thrust, *(c for t in forces.torque for c in t), *(c for m in forces.motor_forces for c in m)]
    out += [c for m in (state.motors or ()) for c in m]
    return out


@pytest.mark.parametrize("payload", [True, False])
@pytest.mark.parametrize("lag", [0.0, 0.03])
def test_a_step_in_c_is_the_python_model_s(payload, lag):
    robots = ("a", "b", "c")
    data = payload_team(robots, motors={"time_constant": lag})
    if not payload:
        data.pop("payload")
        for r in data["robots"]:
            r.pop("cable")
            r["position"] = [0.0, 0.0, 1.0]
    config = config_of(data)
    team, _ = Team.from_config(config)
    native = NativeTeam(team, config.physics_step)
    rng = np.random.default_rng(1)
    for _ in range(300):
        state = random_state(team, rng)
        commands = [tuple(rng.uniform(-0.05, 0.2, size=4).tolist()) for _ in robots]
        python = team.step(state, commands, config.physics_step, 2)
        c = native.step(state, commands, config.physics_step, 2)
        assert python[0].t == c[0].t
        assert np.max(np.abs(np.subtract(flat(*python), flat(*c)))) <= 1e-12


@pytest.mark.parametrize("implementation", ["python", "firmware"])
def test_the_seed_hover_in_c_is_the_python_model_s_in_closed_loop(implementation, tmp_path, monkeypatch):
    data = yaml.safe_load((ROOT / "experiments" / "paper_hover_qp.yaml").read_text())
    data["controller"]["implementation"] = implementation
    config = config_of(data)
    sim.simulate(config, tmp_path / "c.mcap")
    monkeypatch.setattr(taut_native, "NativeTeam", type("Python", (), {"from_config": staticmethod(Team.from_config)}))
    sim.simulate(config, tmp_path / "python.mcap")
    c, python = read_log(tmp_path / "c.mcap"), read_log(tmp_path / "python.mcap")
    for topic in ("/payload/state", *(f"/robots/{r}/state" for r in config.robot_names)):
        a, b = c.messages(topic), python.messages(topic)
        assert len(a) == len(b) == 1000
        worst = max(abs(x - y) for (_, ma), (_, mb) in zip(a, b) for key in ("position", "velocity")
                    for x, y in zip(ma[key], mb[key]))
        assert worst <= 1e-12, topic
