"""Calls to the sim's services whose answers arrive.

A service being there (`wait_for_service`) says only that its server reads our requests. The
answers travel on a topic of their own, which DDS matches separately, and the server's
middleware (Fast DDS) waits only 100 ms for its answer writer to know a new client before it
drops the answer. On a busy machine, or from another host, a new client's first answer can so be
lost while its request took effect. A request of /asim/push with an empty body pushes nothing
and is answered at once (`PUSH_PROBE_BODY`), so it can be sent again and again until one answer
comes: from then on the sim knows the probing client's answer reader, and every answer reader
this participant announced before it (DDS announces a participant's readers in order). So a
client is confirmed by probing from a client of /asim/push created after it.
"""
from __future__ import annotations

import time

from asim_msgs.srv import Push

from asim_ros.topics import PUSH_PROBE_BODY

# s one probe waits for its answer before the next is sent
PROBE_WAIT_S = 1.0


def probe_request() -> Push.Request:
    request = Push.Request()
    request.body = PUSH_PROBE_BODY
    return request


def spin_until(done, timeout: float, spin_once) -> bool:
    """Spin until `done()` or `timeout` s have passed; `done()` at the end."""
    deadline = time.monotonic() + timeout
    while not done() and (left := deadline - time.monotonic()) > 0.0:
        spin_once(min(left, 0.05))
    return done()


def answer(client, request, timeout: float, spin_once):
    """The answer to `request` through `client`, or None when none came within `timeout` s.
    `spin_once(seconds)` spins whatever executes the client's node."""
    future = client.call_async(request)
    if spin_until(future.done, timeout, spin_once):
        return future.result()
    client.remove_pending_request(future)
    return None


def answers_reach_us(probe_client, timeout: float, spin_once) -> bool:
    """Probe /asim/push through `probe_client` until one probe is answered (True), or `timeout`
    s pass (False). A probe whose answer is lost does no harm, so it is sent again."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0.0:
        if answer(probe_client, probe_request(), min(PROBE_WAIT_S, left), spin_once) is not None:
            return True
    return False
