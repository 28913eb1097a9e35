"""Spec section `sensing`: what each robot knows, when not the true state (docs/spec.md)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field

from cabletrans_cli.spec.fields import Model, Number, Triple, whole_number

MAX_NOISE = 1.0  # m, m/s, rad or rad/s: far beyond any sensor worth simulating


class Mocap(Model):
    """The motion-capture system: frames of every body's position, sent from the host."""

    rate: Number(0.1, 10_000.0, above=0.0) = 100.0  # Hz; must divide the control rate
    latency: Number(0.0, 10.0) = 0.0  # s, from capture until the host sends the frame
    noise: Triple(0.0, MAX_NOISE) = (0.0, 0.0, 0.0)  # m, standard deviation per axis
    drop: Number(0.0, 1.0) = 0.0  # probability that a frame is lost
    resolution: Number(0.0, 1.0) = 0.0  # m, positions rounded to it (packed positions: 0.001); 0: not rounded
    attitude_noise: Number(0.0, MAX_NOISE) = 0.0  # rad, per axis of a small rotation: a rigid payload's attitude


class Radio(Model):
    """The host's packets to each robot: each delayed and lost on its own."""

    delay: Number(0.0, 10.0) = 0.0  # s
    loss: Number(0.0, 1.0) = 0.0  # probability that a packet to a robot is lost


class Estimate(Model):
    """Each robot's estimate of its own state: the truth behind a first-order lag (position and
    velocity) plus Gaussian noise."""

    position_noise: Number(0.0, MAX_NOISE) = 0.0  # m, standard deviation per axis
    velocity_noise: Number(0.0, MAX_NOISE) = 0.0  # m/s
    attitude_noise: Number(0.0, MAX_NOISE) = 0.0  # rad, per axis of a small rotation
    rate_noise: Number(0.0, MAX_NOISE) = 0.0  # rad/s
    lag: Number(0.0, 10.0) = 0.0  # s, time constant of position and velocity; 0: none


class Sensing(Model):
    seed: Annotated[int, BeforeValidator(whole_number), Field(ge=0, le=2**63 - 1)] = 0
    mocap: Mocap = Mocap()
    radio: Radio = Radio()
    estimate: Estimate = Estimate()
