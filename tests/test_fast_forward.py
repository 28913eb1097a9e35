"""Steady stretches of a firmware run go to one C call
(cabletrans_cli.fast_forward): the logs, events and results must be those of the tick-by-tick
loop, through collisions, contacts, slack cables and allocations that fall back. And the
hybrid physics' C read-back (tensions and contacts from the model's sensors) must say what
MuJoCo's own constraint and contact lists say."""

from pathlib import Path

import pytest
import yaml

from cabletrans_cli import sim
from cabletrans_cli.fast_forward import FastForward
from cabletrans_cli.log import read_log
from specs import config_of

mujoco = pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parent.parent
WALL_CLOCK = ("wall_time_s", "real_time_factor", "log")  # summary fields that measure the machine


def flight(name: str, **qp) -> dict:
    data = yaml.safe_load((ROOT / "experiments" / name).read_text())
    data["controller"]["implementation"] = "firmware"
    data["controller"].setdefault("qp", {}).update(qp)
    return data


def without_timing(topic: str, message: dict) -> dict:
    if topic.endswith("/allocation"):
        return {**message, "solve_time_us": None}  # the solver's wall-clock time
    if topic == "/summary":
        return {k: v for k, v in message.items() if k not in WALL_CLOCK}
    return message


def run_both(data: dict, tmp_path: Path, monkeypatch):
    """(the fast-forwarded run's result, its log, the plain loop's result, its log, the ticks
    fast-forwarded)."""
    config = config_of(data)
    ran = []
    original = FastForward.run

    def counted(self, *args):
        out = original(self, *args)
        ran.append(out[0])
        return out

    monkeypatch.setattr(FastForward, "run", counted)
    fast = sim.simulate(config, tmp_path / "fast.mcap")
    monkeypatch.setattr(FastForward, "applies", staticmethod(lambda config, physics, ground: False))
    plain = sim.simulate(config, tmp_path / "plain.mcap")
    return fast, read_log(tmp_path / "fast.mcap"), plain, read_log(tmp_path / "plain.mcap"), sum(ran)


def assert_same_logs(a, b):
    assert a.topics() == b.topics()
    for topic in sorted(a.topics()):
        ma, mb = a.messages(topic), b.messages(topic)
        assert len(ma) == len(mb), topic
        for (ta, xa), (tb, xb) in zip(ma, mb):
            assert ta == tb and without_timing(topic, xa) == without_timing(topic, xb), (topic, ta)


@pytest.mark.parametrize("name", ["paper_flight_qp.yaml", "paper_flight_baseline.yaml",
                                  "paper_hover_qp.yaml", "paper_hover_baseline.yaml"])
def test_fast_forward_leaves_the_seed_runs_as_the_loop_runs_them(name, tmp_path, monkeypatch):
    """The seed flights on the hybrid physics and the seed hovers on the taut model in C."""
    fast, fast_log, plain, plain_log, forwarded = run_both(flight(name), tmp_path, monkeypatch)
    ticks = round(plain.sim_time * 500)
    # every tick is steady but the first, those where something happens and (a flight) the
    # procedure's looks, one in five; the logged ones run in C as well
    assert forwarded > (0.78 if "flight" in name else 0.99) * ticks
    assert fast.status == plain.status and fast.sim_time == plain.sim_time
    assert fast.rms_error == plain.rms_error and fast.min_distance == plain.min_distance
    assert [(c.time, c.pair, c.distance) for c in fast.collisions] == [(c.time, c.pair, c.distance) for c in plain.collisions]
    if "baseline" in name:
        assert plain.collisions  # its robots meet: the fast path went through a collision
    assert_same_logs(fast_log, plain_log)


def test_allocations_that_fall_back_are_left_to_the_loop(tmp_path, monkeypatch):
    # cables limited to 0.07 N: at hover the QP is infeasible on some ticks and not on others;
    # an integral term, so a tick the fast path tried and undid would show if it were not undone
    data = flight("paper_flight_qp.yaml", max_tension=0.07)
    data["controller"]["gains"] = {"payload": {"ki": [2.0, 2.0, 2.0]}}
    fast, fast_log, plain, plain_log, forwarded = run_both(data, tmp_path, monkeypatch)
    assert 0 < plain.qp_failures == fast.qp_failures and forwarded > 0
    assert_same_logs(fast_log, plain_log)


def test_sensed_tensions_and_contacts_are_mujocos_own(tmp_path, monkeypatch):
    """Every step of the baseline flight (ground contacts, robots touching, cables slack and
    taut): the tensions are the cables' limit-constraint forces and the contacts the body pairs
    of MuJoCo's contact list."""
    from cabletrans_cli.physics.hybrid import HybridTeam

    checked = {"steps": 0, "taut": 0, "contacts": set()}
    read = HybridTeam.read

    def checking(self):
        state, forces = read(self)
        d, m = self.data, self.model
        tensions = [0.0] * len(forces.tensions)
        rows = slice(d.ne + d.nf, d.ne + d.nf + d.nl)  # the tendon limits: the model's only limits
        for cable, force in zip(d.efc_id[rows].tolist(), d.efc_force[rows].tolist()):
            tensions[cable] = force
        assert list(forces.tensions) == tensions
        names = {0: "ground", m.body("payload").id: "payload"}
        names.update({m.body(f"robot{k}").id: name for k, name in enumerate(self.names)})
        pairs = {tuple(sorted((names[m.geom_bodyid[g1]], names[m.geom_bodyid[g2]])))
                 for g1, g2 in d.contact.geom[: d.ncon].tolist()}
        assert forces.contacts == tuple(sorted(pairs))
        checked["steps"] += 1
        checked["taut"] += any(t > 0 for t in tensions)
        checked["contacts"] |= pairs
        return state, forces

    monkeypatch.setattr(HybridTeam, "read", checking)
    monkeypatch.setattr(FastForward, "applies", staticmethod(lambda config, physics, ground: False))
    sim.simulate(config_of(flight("paper_flight_baseline.yaml")), tmp_path / "a.mcap")
    assert checked["steps"] > 10_000 and checked["taut"] > 5_000
    assert {("cf1", "ground"), ("ground", "payload"), ("cf1", "cf2")} <= checked["contacts"]
