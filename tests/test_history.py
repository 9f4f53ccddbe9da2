"""The loop's bounded histories behave like bounded deques (the reference here), at a fixed size."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from saos_companion.runtime.history import Ring, SampleRing, TickSample


@pytest.mark.parametrize("n", [0, 1, 6, 7, 8, 23])
def test_ring_matches_a_bounded_deque(n):
    ring, ref = Ring(7), deque(maxlen=7)
    for i in range(n):
        ring.append(i * 0.5)
        ref.append(i * 0.5)
    assert len(ring) == len(ref) and bool(ring) == bool(ref)
    assert list(ring) == list(ref) and np.array_equal(np.asarray(ring), np.array(ref, float))
    for i in range(-len(ref), len(ref)):
        assert ring[i] == ref[i]
    with pytest.raises(IndexError):
        ring[len(ref)]
    assert list(ring.last(3)) == list(ref)[-3:]
    ring.clear()
    assert len(ring) == 0 and not ring


def test_integer_ring_keeps_nanoseconds_exactly():
    ring = Ring(3, np.int64)
    for t in (10**18 + 1, 10**18 + 2, 10**18 + 3, 10**18 + 4):
        ring.append(t)
    assert list(ring) == [10**18 + 2, 10**18 + 3, 10**18 + 4]


def test_sample_ring_gives_back_the_last_samples():
    ring, ref = SampleRing(5), deque(maxlen=5)
    states, presets, modes = ("WAITING", "ENGAGED", "FAILSAFE"), ("BASE", "SAOS"), ("-", "full", "reduced-yz")
    for i in range(12):
        s = TickSample(0.01 * i, states[i % 3], presets[i % 2], modes[i % 3], None if i % 4 == 0 else
                       (i, -i, 0.5 * i), None if i % 5 == 0 else i / 100, i % 2 == 0,
                       None if i % 3 == 0 else (1.0, 0.0, -2.0 - 0.1 * i))
        ring.append(s.t_s, s.state, s.preset, s.mode, s.position, s.throttle, s.sent, s.reference)
        ref.append(s)
    assert len(ring) == 5 and list(ring) == list(ref)
