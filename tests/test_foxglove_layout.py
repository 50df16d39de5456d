"""The Foxglove layout in foxglove/: a 3D panel on /asim/markers in frame world, and plots whose
message paths name fields that the messages really have (an index, only into a fixed-size array
long enough for it)."""
import json
import re
from pathlib import Path

from asim_msgs.msg import AnchorReport, Certificate, RobotState

LAYOUT = Path(__file__).resolve().parents[1] / 'foxglove' / 'asim.json'
TYPES = {'/asim/certificate': Certificate, '/asim/robot_state': RobotState, '/asim/anchor': AnchorReport}


def panels_in(node):
    if isinstance(node, str):
        return [node]
    return panels_in(node['first']) + panels_in(node['second'])


def test_layout_panels_and_message_paths():
    layout = json.loads(LAYOUT.read_text())
    configs = layout['configById']
    assert sorted(panels_in(layout['layout'])) == sorted(configs)     # every panel is placed
    three_d = [c for key, c in configs.items() if key.startswith('3D!')]
    assert len(three_d) == 1
    assert three_d[0]['followTf'] == 'world'
    assert three_d[0]['topics']['/asim/markers']['visible'] is True
    plotted = set()
    for key, config in configs.items():
        if not key.startswith('Plot!'):
            continue
        for path in config['paths']:
            topic, field = path['value'].rsplit('.', 1)
            field, index = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', field).groups()
            field_type = TYPES[topic].get_fields_and_field_types().get(field)
            assert field_type is not None, path['value']
            if index is not None:
                size = re.fullmatch(r'\w+\[(\d+)\]', field_type)
                assert size and int(index) < int(size.group(1)), (path['value'], field_type)
            assert path['timestampMethod'] == 'headerStamp'                 # simulation time
            plotted.add(path['value'])
    assert {'/asim/certificate.error', '/asim/certificate.v', '/asim/certificate.bound',
            '/asim/robot_state.cop_x', '/asim/robot_state.cop_margin', '/asim/anchor.cwc_margin'} <= plotted
