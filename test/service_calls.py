"""A service call from a test's probe node that survives a loaded machine.

A request sent while the server's side of discovery is still settling (its reply writer
not yet matched to the probe) is never answered: the client saw the service, the server
never saw whom to answer. Such a request is sent again; every request the tests send
this way asks for the same outcome each time (a parameter set to a value, enable true),
so a second copy changes nothing but the log.
"""

from __future__ import annotations

import time
from typing import Any

#: s to wait for one answer, and how many times a request goes out
ANSWER_TIMEOUT = 10.0
TRIES = 3


def call(client: Any, request: Any, executor: Any, timeout: float = ANSWER_TIMEOUT, tries: int = TRIES) -> Any:
    """The response to ``request``, spinning ``executor`` while it comes; a request with no
    answer within ``timeout`` s is dropped and sent again, up to ``tries`` times."""
    for _ in range(tries):
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f"{client.srv_name}: no answer to {tries} requests of {timeout:.0f} s each")
