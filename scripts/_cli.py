"""Command-line pieces that several scripts share. Standard library only: scripts parse their
arguments before the project's environment is in force."""
from __future__ import annotations


def add_push_case_arguments(parser, default_note: str = 'the default cases') -> None:
    """--body, --point, --duration, --directions: which pushes a sweep or a bound tries."""
    parser.add_argument('--body', help=f'push this body only (default: {default_note})')
    parser.add_argument('--point', type=float, nargs=3, metavar=('X', 'Y', 'Z'),
                        help='point of application in the body frame, m (with --body)')
    parser.add_argument('--duration', type=float, default=0.1, help='push duration, s (default 0.1)')
    parser.add_argument('--directions', nargs='+', default=['+x', '-x'], choices=['+x', '-x'],
                        help='push directions (default both; write a single -x as --directions=-x)')
