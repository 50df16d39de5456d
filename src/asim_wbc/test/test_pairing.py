"""The wbc's pairing of joint states with commands (asim_wbc.pairing), in both modes."""
import numpy as np
import pytest

from asim_wbc.pairing import ANSWER, DROP, REPEAT, WAIT, WATCHDOG, Pairing

MS = 1_000_000
Q, V = np.zeros(4), np.ones(4)


def command(value):
    return np.full(3, float(value))


@pytest.mark.parametrize('realtime', [False, True])
def test_a_state_is_answered_by_its_own_command_in_either_order(realtime):
    p = Pairing(realtime, command_timeout_ns=50 * MS)
    assert p.on_state(1 * MS, Q, V).kind == WAIT
    d = p.on_command(1 * MS, command(1))
    assert (d.kind, d.stamp, d.command[0]) == (ANSWER, 1 * MS, 1.0)
    assert p.on_command(2 * MS, command(2)).kind == WAIT
    d = p.on_state(2 * MS, Q, V)
    assert (d.kind, d.stamp, d.command[0]) == (ANSWER, 2 * MS, 2.0)
    assert d.v is V


def test_lockstep_never_answers_a_state_with_another_states_command():
    p = Pairing(False, command_timeout_ns=50 * MS)
    p.on_state(1 * MS, Q, V)
    p.on_state(2 * MS, Q, V)
    d = p.on_command(2 * MS, command(2))
    assert (d.kind, d.stamp) == (ANSWER, 2 * MS)
    d = p.on_command(1 * MS, command(1))                # its state is older than the answered one
    assert d.kind == DROP and 'not newer' in d.reason


def test_realtime_answers_the_newest_state_with_a_command_whose_state_was_dropped():
    p = Pairing(True, command_timeout_ns=50 * MS)
    p.on_state(3 * MS, Q, V)                           # the state of 2 ms never reached the wbc
    d = p.on_command(2 * MS, command(2))
    assert (d.kind, d.stamp, d.command[0]) == (ANSWER, 3 * MS, 2.0)
    assert p.on_command(3 * MS, command(3)).kind == WAIT   # already answered: used once, no drop
    assert p.on_state(4 * MS, Q, V).kind == WAIT


def test_a_repeated_state_gets_the_last_answer_again_and_older_ones_are_dropped():
    p = Pairing(False, command_timeout_ns=50 * MS)
    p.on_state(0, Q, V)
    p.on_command(0, command(0))
    assert p.on_state(0, Q, V).kind == REPEAT
    p.on_state(2 * MS, Q, V)
    p.on_command(2 * MS, command(2))
    d = p.on_state(1 * MS, Q, V)
    assert d.kind == DROP and 'not newer' in d.reason


def test_the_watchdog_answers_when_commands_are_stale_counted_from_the_first_state():
    p = Pairing(True, command_timeout_ns=20 * MS)
    assert p.on_state(100 * MS, Q, V).kind == WAIT      # joined a running graph: give it time
    assert p.on_state(120 * MS, Q, V).kind == WAIT
    d = p.on_state(121 * MS, Q, V)
    assert (d.kind, d.stamp, d.command) == (WATCHDOG, 121 * MS, None)
    p.on_command(130 * MS, command(1))                  # the interface is back
    assert p.on_state(131 * MS, Q, V).kind == WAIT
    assert p.on_state(151 * MS, Q, V).kind == WATCHDOG


def test_a_late_command_still_counts_as_a_sign_of_life():
    p = Pairing(True, command_timeout_ns=20 * MS)
    p.on_state(10 * MS, Q, V)
    p.on_state(40 * MS, Q, V)                           # stale: watchdog, answered 40 ms
    p.command_seen(35 * MS)
    assert p.command_is_stale(50 * MS) is False
    assert p.on_state(50 * MS, Q, V).kind == WAIT


def test_waiting_states_and_commands_expire_after_the_window():
    p = Pairing(False, command_timeout_ns=10_000 * MS, window_ns=50 * MS)
    p.on_command(200 * MS, command(1))
    p.on_state(1 * MS, Q, V)
    p.on_state(100 * MS, Q, V)
    assert 1 * MS not in p.states and 100 * MS in p.states
    assert p.on_state(300 * MS, Q, V).kind == WAIT
    assert 200 * MS not in p.commands and 100 * MS not in p.states


def test_take_answers_a_waiting_state_for_the_caller():
    p = Pairing(False, command_timeout_ns=50 * MS)
    p.on_state(1 * MS, Q, V, arrival=7.0)
    p.on_state(2 * MS, Q, V, arrival=8.0)
    assert p.waiting() == [(1 * MS, 7.0), (2 * MS, 8.0)]  # oldest first, with their arrival
    q, v, arrival = p.take(2 * MS)
    assert arrival == 8.0 and p.waiting() == []        # the older one can no longer be answered
    assert p.on_state(2 * MS, Q, V).kind == REPEAT
