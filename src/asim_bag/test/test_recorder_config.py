"""The recorder's default topics are the graph's contract (asim_ros.topics)."""
from asim_ros import topics
from asim_ros.config import yaml_parameters


def test_the_recorder_records_every_published_topic_with_its_type():
    listed = dict(entry.rsplit(':', 1) for entry in yaml_parameters('recorder')['topics'])
    # The gap records are the recorder's own, written into the bag, never published.
    published = {t: ty for t, ty in topics.TYPES.items() if t != topics.RECORDING_GAPS}
    assert listed == published
    assert listed[topics.ANCHOR] == 'asim_msgs/msg/AnchorReport'
