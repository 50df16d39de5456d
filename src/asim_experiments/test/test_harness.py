"""The graph harness's choice of ROS domains."""
import pytest

from asim_experiments import harness


def test_domains_come_from_the_default_range_or_the_one_given(monkeypatch):
    monkeypatch.delenv('ASIM_DOMAIN_RANGE', raising=False)
    assert harness.domain_range() == range(101, 201)
    assert 101 <= harness.unique_domain_id() <= 200
    monkeypatch.setenv('ASIM_DOMAIN_RANGE', '60-79')
    picks = [harness.unique_domain_id() for _ in range(20)]
    # Successive picks of one process differ until the range is used up: parallel graphs
    # started from one process never share a domain.
    assert sorted(picks) == list(range(60, 80))


@pytest.mark.parametrize('text', ['60', '60-', 'a-b', '80-60', '200-300', '-1-5'])
def test_a_malformed_domain_range_is_refused(monkeypatch, text):
    monkeypatch.setenv('ASIM_DOMAIN_RANGE', text)
    with pytest.raises(ValueError, match='ASIM_DOMAIN_RANGE'):
        harness.domain_range()
