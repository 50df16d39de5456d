"""The random-push benchmark's pieces without a graph: the seeded pushes, the Wilson interval and
the paired comparison of two frameworks."""
import math

import pytest

from asim_description import robot
from asim_experiments.random_pushes import (DEFAULT_BODIES, DEFAULT_DURATION_RANGE, DEFAULT_IMPULSE_RANGE,
                                            mcnemar_p, paired_comparison, sample_pushes, summarise,
                                            wilson_interval)

LENGTHS = {b: robot.link_length(b) for b in DEFAULT_BODIES}
DT = 0.001


def test_the_same_seed_gives_the_same_pushes_and_another_seed_others():
    a = sample_pushes(50, 7, LENGTHS, DT)
    assert a == sample_pushes(50, 7, LENGTHS, DT)
    assert a != sample_pushes(50, 8, LENGTHS, DT)
    # The first pushes of a long run are those of a short one.
    assert sample_pushes(5, 7, LENGTHS, DT) == a[:5]


def test_a_seed_gives_these_pushes_on_any_machine():
    # numpy's PCG64 and its uniform and integer draws are platform independent: the values are
    # a property of the seed, not of this machine.
    first = sample_pushes(1, 1, LENGTHS, DT)[0]
    assert first['body'] == 'link3' and first['direction'] == '+x' and first['duration'] == 0.072
    assert first['point'][2] == pytest.approx(0.997987, abs=1e-6)
    assert first['impulse'] == pytest.approx(5.743247, abs=1e-6)


def test_pushes_lie_within_the_ranges_on_valid_bodies_and_points():
    pushes = sample_pushes(2000, 3, LENGTHS, DT, impulse_range=(2.0, 3.0), duration_range=(0.0504, 0.1))
    for p in pushes:
        assert p['body'] in DEFAULT_BODIES
        assert p['point'][:2] == [0.0, 0.0] and 0.0 <= p['point'][2] <= LENGTHS[p['body']]
        assert p['direction'] in ('+x', '-x')
        assert 2.0 <= p['impulse'] <= 3.0
        # On the physics-step grid and inside the range, though 0.0504 is not on it.
        assert 0.051 <= p['duration'] <= 0.1
        assert p['duration'] / DT == pytest.approx(round(p['duration'] / DT), abs=1e-9)
    # Every body, both directions, both ends of the ranges are reached (uniform draws).
    assert {p['body'] for p in pushes} == set(DEFAULT_BODIES)
    assert {p['direction'] for p in pushes} == {'+x', '-x'}
    for body in DEFAULT_BODIES:
        zs = [p['point'][2] for p in pushes if p['body'] == body]
        assert min(zs) < 0.05 * LENGTHS[body] and max(zs) > 0.95 * LENGTHS[body]
    assert min(p['impulse'] for p in pushes) < 2.05 and max(p['impulse'] for p in pushes) > 2.95
    assert sum(p['direction'] == '+x' for p in pushes) == pytest.approx(1000, abs=100)


def test_the_default_ranges_are_the_documented_ones():
    assert DEFAULT_IMPULSE_RANGE == (1.0, 6.0) and DEFAULT_DURATION_RANGE == (0.05, 0.2)
    pushes = sample_pushes(500, 11, LENGTHS, DT)
    assert all(1.0 <= p['impulse'] <= 6.0 and 0.05 <= p['duration'] <= 0.2 for p in pushes)


@pytest.mark.parametrize('kwargs, message', [
    (dict(n=0), 'number of pushes'),
    (dict(impulse_range=(3.0, 2.0)), 'impulse range'),
    (dict(impulse_range=(0.0, 2.0)), 'impulse range'),
    (dict(duration_range=(0.05, math.nan)), 'duration range'),
    (dict(duration_range=(0.0502, 0.0508)), 'no whole number of physics steps'),
])
def test_bad_sampling_arguments_are_refused(kwargs, message):
    args = {**dict(n=3, seed=1, lengths=LENGTHS, physics_dt=DT), **kwargs}
    with pytest.raises(ValueError, match=message):
        sample_pushes(**args)


@pytest.mark.parametrize('k, n, lo, hi', [
    # Newcombe, Statistics in Medicine 17 (1998) 857-872, Table I, method 3 (score, no correction).
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
    # Symmetric about 1/2, and the ends at 0 and n successes.
    (5, 10, 0.2366, 0.7634),
    (10, 10, 0.7225, 1.0),
])
def test_wilson_interval_gives_the_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=6e-5)


def test_wilson_interval_is_exact_at_the_ends_and_refuses_nonsense():
    assert wilson_interval(0, 7)[0] == 0.0 and wilson_interval(7, 7)[1] == 1.0
    assert wilson_interval(3, 7, z=0.0) == pytest.approx((3 / 7, 3 / 7))
    for k, n in ((1, 0), (-1, 5), (6, 5)):
        with pytest.raises(ValueError):
            wilson_interval(k, n)


def test_the_summary_counts_each_criterion():
    outcome = lambda a, b: {'recovered': {'fall_threshold': a, 'flat_sole': b}}  # noqa: E731
    results = {'proposed': [outcome(True, False), outcome(True, True), outcome(False, False)]}
    summary = summarise([{}, {}, {}], results)['proposed']
    assert summary['fall_threshold']['recovered'] == 2 and summary['flat_sole']['recovered'] == 1
    assert summary['flat_sole']['pushes'] == 3 and summary['flat_sole']['rate'] == pytest.approx(1 / 3)
    assert summary['flat_sole']['ci95'] == list(wilson_interval(1, 3))


def test_the_exact_mcnemar_p_of_known_counts():
    assert mcnemar_p(0, 0) == 1.0 and mcnemar_p(3, 3) == 1.0
    assert mcnemar_p(5, 0) == pytest.approx(2 / 32)          # 2 * 0.5^5
    assert mcnemar_p(0, 5) == mcnemar_p(5, 0)
    assert mcnemar_p(28, 1) == pytest.approx(2 * 30 / 2 ** 29)
    with pytest.raises(ValueError):
        mcnemar_p(-1, 2)


def _result(pushes, verdicts):
    """A random_pushes.json-like result: framework -> per push (fall threshold, flat sole)."""
    return dict(summary={fw: {} for fw in verdicts}, pushes=[
        dict(push, frameworks={fw: {'recovered': dict(fall_threshold=v[i][0], flat_sole=v[i][1])}
                               for fw, v in verdicts.items()}) for i, push in enumerate(pushes)])


def test_two_frameworks_are_compared_push_by_push():
    pushes = sample_pushes(4, 3, LENGTHS, DT)
    a = _result(pushes, {'proposed': [(1, 1), (1, 0), (0, 0), (1, 1)], 'standard': [(1, 0), (0, 0), (1, 0), (1, 1)]})
    c = paired_comparison(a, 'proposed', a, 'standard')
    assert c['fall_threshold'] == dict(recovered_a=3, recovered_b=3, only_a=1, only_b=1, p=1.0)
    assert c['flat_sole'] == dict(recovered_a=2, recovered_b=1, only_a=1, only_b=0, p=1.0)
    # Another file with the same pushes pairs the same way; other pushes or frameworks are refused.
    b = _result(pushes, {'standard': [(0, 0)] * 4})
    assert paired_comparison(a, 'proposed', b, 'standard')['fall_threshold']['only_a'] == 3
    with pytest.raises(ValueError, match='same pushes'):
        paired_comparison(a, 'proposed', _result(sample_pushes(4, 4, LENGTHS, DT), {'standard': [(0, 0)] * 4}),
                          'standard')
    with pytest.raises(ValueError, match='same pushes'):
        paired_comparison(a, 'proposed', _result(pushes[:3], {'standard': [(0, 0)] * 3}), 'standard')
    with pytest.raises(ValueError, match="no framework 'unconstrained'"):
        paired_comparison(a, 'unconstrained', a, 'standard')
