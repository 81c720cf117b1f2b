"""A payload persists, a collision ends: the persistence test and the collision it gives."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.errors import ConfigError
from fdi.faults import FaultClass
from fdi.isolate.isolator import Isolation, IsolatorConfig
from fdi.isolate.persistence import (
    PERSISTENCE,
    confirmed_payload,
    ended_collision,
    persists,
    tail_length,
)
from fdi.monitor.adaptation import AdaptationSpec, ModelAdaptation
from fdi.monitor.pipeline import _rebases_on


def test_the_share_kept_decides_against_half_the_torque() -> None:
    c = np.tile([2.0, -1.0], (8, 1))  # |c_k|² = 5, 8 samples: sum |c|² = 40
    assert persists(c, 0.6 * c)  # share 0.6 >= 0.5
    assert not persists(c, 0.4 * c)  # 0.4 < 0.5
    assert persists(c, PERSISTENCE * c)  # exactly the share: still there
    # a residual orthogonal to the torque keeps none of it: [1, 2] . [2, -1] = 0
    assert not persists(c, np.tile([1.0, 2.0], (8, 1)))
    # half the samples at c, half at 0 (ended halfway): share 0.5
    half = np.vstack([c[:4], np.zeros((4, 2))])
    assert persists(c, half) and not persists(c, half, share=0.51)


def test_nothing_to_confirm_and_bad_shapes() -> None:
    assert not persists(np.zeros((4, 2)), np.ones((4, 2)))
    assert not persists(np.full((4, 2), np.nan), np.ones((4, 2)))
    with pytest.raises(ValueError, match=r"\(4, 2\).*\(3, 2\)"):
        persists(np.ones((4, 2)), np.ones((3, 2)))
    assert (tail_length(200), tail_length(5), tail_length(3)) == (50, 2, 2)


def _payload(dm: float = 1.5) -> Isolation:
    scores = {
        FaultClass.SENSOR: 0.05, FaultClass.ACTUATOR: 0.05,
        FaultClass.EXTERNAL: 0.15, FaultClass.MODEL_CHANGE: 0.75,
    }  # fmt: skip
    feats = {"payload_kg": dm, "collision_joint": 2.0}
    return Isolation(0, FaultClass.MODEL_CHANGE, 0.75, scores, "tool mass", feats, 0.6)


def test_an_ended_payload_is_the_collision_on_the_outermost_joint() -> None:
    got = ended_collision(_payload(), 0.2, IsolatorConfig())
    assert (got.fault_class, got.joint) == (FaultClass.EXTERNAL, 2)
    # external takes the pair's two scores: 0.15 + 0.75; model change 0; the sum stays 1
    assert got.confidence == pytest.approx(0.9)
    assert got.scores[FaultClass.MODEL_CHANGE] == 0.0
    assert sum(got.scores.values()) == pytest.approx(1.0)
    # margin over external's rivals (sensor, model change): 0.9 - 0.05
    assert got.margin == pytest.approx(0.85) and not got.low_confidence
    assert "ended within 0.2 s" in got.explanation and "1.50 kg" in got.explanation


def test_a_low_confidence_isolation_is_not_re_based_on() -> None:
    sure = Isolation(2, FaultClass.ACTUATOR, 0.6, {}, "", {}, 0.4, False)
    doubtful = Isolation(2, FaultClass.ACTUATOR, 0.4, {}, "", {}, 0.1, True)
    assert _rebases_on(sure) and not _rebases_on(doubtful)
    assert not _rebases_on(Isolation(2, FaultClass.SENSOR, 0.9, {}, "", {}, 0.8, False))


def test_the_adaptation_restores_a_snapshot_row_by_row() -> None:
    ad = ModelAdaptation(AdaptationSpec(enabled=True), np.array([10.0, 5.0]), dt=1e-3, kdt=0.1,
                         batch=2)  # fmt: skip
    rng = np.random.default_rng(3)
    ad.torque(np.array([[0.3, -0.2], [0.1, 0.4]]))
    for _ in range(20):
        ad.update(rng.normal(size=(2, 2)), None)
    kept = ad.snapshot()
    theta0, p0 = kept[0].copy(), kept[1].copy()
    for _ in range(20):
        ad.torque(rng.normal(size=(2, 2)))
        ad.update(rng.normal(size=(2, 2)), None)
    moved = ad.theta[1].copy()
    assert not np.allclose(moved, theta0[1])
    ad.restore([0], kept)  # row 0 back, row 1 as it is
    assert np.array_equal(ad.theta[0], theta0[0]) and np.array_equal(ad._p[0], p0[0])
    assert np.array_equal(ad.theta[1], moved)


def test_a_payload_still_there_takes_the_pairs_scores_and_loses_its_doubt() -> None:
    scores = {
        FaultClass.SENSOR: 0.1, FaultClass.ACTUATOR: 0.1,
        FaultClass.EXTERNAL: 0.35, FaultClass.MODEL_CHANGE: 0.45,
    }  # fmt: skip
    why = "low confidence (margin 0.10 < 0.2): residual fits a tool mass"
    doubt = Isolation(0, FaultClass.MODEL_CHANGE, 0.45, scores, why, {"payload_kg": 0.5}, 0.1, True)
    got = confirmed_payload(doubt, 0.2, IsolatorConfig())
    assert (got.fault_class, got.joint) == (FaultClass.MODEL_CHANGE, 0)
    # 0.45 + 0.35; its rivals sensor and actuator 0.1 each, external now 0: margin 0.7
    assert got.confidence == pytest.approx(0.8) and got.margin == pytest.approx(0.7)
    assert not got.low_confidence and _rebases_on(got) and not _rebases_on(doubt)
    assert got.explanation.startswith("residual fits a tool mass; still there 0.2 s")


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_a_bad_persistence_time_is_refused(bad: float) -> None:
    with pytest.raises(ConfigError, match="persistence_time.*seconds >= 0"):
        IsolatorConfig(persistence_time=bad)
