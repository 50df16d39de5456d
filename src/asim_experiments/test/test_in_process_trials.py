"""The single-process trials: one lockstep push from rest judged like the graph's trials."""
from pathlib import Path

import pytest

from asim_experiments.push_sweep import InProcessTrials
from asim_sim.balance import RecoveryCriteria

CASE = {'body': 'link3', 'point': [0.0, 0.0, 1.0], 'direction': '+x', 'duration': 0.1}


def test_realtime_is_refused_with_the_reason():
    with pytest.raises(ValueError, match='lockstep only'):
        InProcessTrials('proposed', Path('.'), RecoveryCriteria(settle_time=1.0), [], None, 'realtime')


def test_a_small_push_is_recovered_and_a_huge_one_is_not():
    trials = InProcessTrials('standard', Path('.'), RecoveryCriteria(settle_time=1.0), [])
    assert trials.trial(CASE, 1.0)[0]
    recovered, why = trials.trial(CASE, 12.0)
    assert not recovered and why
