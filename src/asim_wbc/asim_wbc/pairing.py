"""Which joint state each torque answers: the wbc's pairing of states and commands, free of ROS.

States (/joint_states) and the commands computed for them (/asim/momentum_rate, stamped with
the state they came from) arrive in either order. A state is answered once, with:
- the command of its own stamp (lockstep: only that, so runs are deterministic);
- in realtime, also a command whose own state was pushed out of the one-deep queue unread: it
  answers the newest state waiting (u_task a step or two old, through the current dynamics), so
  that no command of a busy interface is wasted, and every command still answers one state;
- the watchdog (joint damping), when the newest command is older than `command_timeout_ns`
  (before any command, counted from the first state seen, so that a wbc joining a running graph
  gives the interface that long to answer).
The sim repeats its first state until it is answered: a repeat gets the same answer again.
The standard framework's commands are plans, which answer many states: it only reports their
stamps (`command_seen`) and takes the waiting states it can answer (`take`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# States and commands waiting for their partner are kept for this long (ns of sim time).
PAIRING_WINDOW_NS = 50_000_000

REPEAT, DROP, WAIT, ANSWER, WATCHDOG = 'repeat', 'drop', 'wait', 'answer', 'watchdog'


@dataclass(frozen=True)
class Decision:
    """What to do now. ANSWER: torque for `stamp` from (q, v, command); WATCHDOG: damping
    for `stamp` from (q, v); REPEAT: publish the last answer again; DROP: count `reason`;
    WAIT: nothing yet."""

    kind: str
    stamp: int = -1
    q: np.ndarray | None = None
    v: np.ndarray | None = None
    command: np.ndarray | None = None
    reason: str = ''


class Pairing:
    def __init__(self, realtime: bool, command_timeout_ns: int, window_ns: int = PAIRING_WINDOW_NS):
        self.realtime = realtime
        self.command_timeout_ns = command_timeout_ns
        self.window_ns = window_ns
        self.states: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}   # q, v, arrival
        self.commands: dict[int, np.ndarray] = {}
        self.latest_command_ns = -1
        self.first_state_ns: int | None = None
        self.answered_ns = -1

    def on_state(self, t: int, q: np.ndarray, v: np.ndarray, arrival: float = 0.0) -> Decision:
        """A state stamped t arrived (`arrival`: the caller's clock, kept with a waiting state)."""
        if t == self.answered_ns:
            return Decision(REPEAT, t)
        if t < self.answered_ns:
            return Decision(DROP, t, reason='stamp not newer than the last answered state')
        if self.first_state_ns is None:
            self.first_state_ns = t
        if t in self.commands:
            return self._answer(t, q, v, self.commands.pop(t))
        if self.command_is_stale(t):
            self._answered(t)
            return Decision(WATCHDOG, t, q, v)
        self.states[t] = (q, v, arrival)
        self._prune(t)
        return Decision(WAIT, t)

    def on_command(self, t: int, command: np.ndarray) -> Decision:
        """A command computed for the state stamped t arrived."""
        self.command_seen(t)
        if t <= self.answered_ns:
            if self.realtime:
                return Decision(WAIT, t)   # a newer state was answered by an earlier command
            return Decision(DROP, t, reason='stamp not newer than the last answered state')
        if t in self.states:
            return self._answer(t, *self.states.pop(t)[:2], command)
        newest = max(self.states, default=-1)
        if self.realtime and newest > t:
            return self._answer(newest, *self.states.pop(newest)[:2], command)
        self.commands[t] = command
        return Decision(WAIT, t)

    def command_seen(self, t: int):
        """A command stamped t exists: even one too late to use shows that its sender is alive."""
        self.latest_command_ns = max(self.latest_command_ns, t)

    def waiting(self) -> list[tuple[int, float]]:
        """(stamp, arrival) of the states waiting for an answer, oldest first."""
        return sorted((t, state[2]) for t, state in self.states.items())

    def take(self, t: int) -> tuple[np.ndarray, np.ndarray, float]:
        """The waiting state t, now answered by the caller (older waiting states are dropped)."""
        state = self.states.pop(t)
        self._answered(t)
        return state

    def command_is_stale(self, t: int) -> bool:
        reference = self.latest_command_ns if self.latest_command_ns >= 0 else self.first_state_ns
        return t - reference > self.command_timeout_ns

    def _answer(self, t, q, v, command) -> Decision:
        self._answered(t)
        return Decision(ANSWER, t, q, v, command)

    def _answered(self, t: int):
        """State t is answered: it and everything waiting from before it can go."""
        self.answered_ns = t
        self._prune(t)

    def _prune(self, now: int):
        for buffer in (self.states, self.commands):
            for t in [t for t in buffer if t < now - self.window_ns or t <= self.answered_ns]:
                del buffer[t]
