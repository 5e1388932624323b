"""The time parameterisation's CoM bound, on a hand-made path."""

from __future__ import annotations

import numpy as np
import pytest

from mcplan.config import load_config
from stages.transitions.timing import sampled_com_acceleration, time_phase


def _nodes(count: int) -> list[np.ndarray]:
    """A base sliding 0.3 m along x, joints still (identity orientation)."""
    nodes = []
    for x in np.linspace(0.0, 0.3, count):
        q = np.zeros(30)
        q[0], q[6] = x, 1.0
        nodes.append(q)
    return nodes


def test_sampled_com_acceleration_counts_the_start_and_the_rest_after():
    com = np.array([[0.001, 0.0], [0.003, 0.0], [0.005, 0.0]])   # 0.01, 0.02, 0.02 m/s after rest at 0
    # the largest change is the stop: 0.02 m/s to rest within one 0.1 s sample
    assert sampled_com_acceleration(com, np.zeros(2), 10.0) == pytest.approx(0.2)


def test_a_phase_is_slowed_down_where_its_samples_outrun_the_com_cap():
    """The CoM wobbles 2 cm between the path's three nodes (a turn no spline through the node CoMs sees):
    the samples then decide the duration, and their CoM acceleration stays under the cap."""
    params = load_config(None, ())["transitions"]
    cap = float(params["com_acceleration_cap_mps2"])

    def wobbling(q):
        q = np.atleast_2d(q)
        return np.stack([q[:, 0] + 0.02 * np.sin(20.0 * np.pi * q[:, 0] / 0.3), np.zeros(len(q))], axis=1)

    def straight(q):
        return np.atleast_2d(q)[:, :2]

    plain = time_phase(_nodes(3), params, com_of=straight)
    slowed = time_phase(_nodes(3), params, com_of=wobbling)
    assert len(slowed) > 1.2 * len(plain)
    start = wobbling(_nodes(3)[0])[0]
    assert sampled_com_acceleration(wobbling(slowed), start, float(params["rate_hz"])) <= cap + 1e-9
    assert sampled_com_acceleration(straight(plain), np.zeros(2), float(params["rate_hz"])) <= cap + 1e-9
