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


def test_an_announced_topic_counts_the_probe_as_a_subscriber_that_never_holds_a_writer_back():
    from rclpy.qos import ReliabilityPolicy
    from sensor_msgs.msg import JointState

    domain = harness.unique_domain_id()
    probe, other = harness.Probe(domain), harness.Probe(domain, f'{harness.PROBE_NODE}_other')
    try:
        pub = other.node.create_publisher(JointState, '/joint_states', harness.history_qos(10))
        probe.announce(JointState, '/joint_states')

        def probe_readers():
            return [i for i in other.node.get_subscriptions_info_by_topic('/joint_states')
                    if i.node_name == probe.node.get_name()]
        # What the sim's --wait-for looks for: the probe's name among the topic's subscribers.
        other.spin_until(probe_readers, 30, 'the probe')
        assert pub.get_subscription_count() == 1
        # Best effort: a reliable writer never repairs, nor waits for, what the probe skips.
        assert probe_readers()[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert probe.received == {}
    finally:
        probe.close()
        other.close()
