"""A workaround for a thread race in Viser 1.1's message buffer.

``AsyncMessageBuffer.push`` (viser/infra/_async_message_buffer.py), called
from whatever thread updates a handle, calls ``message_event.set()`` on an
``asyncio.Event`` directly and then again through
``loop.call_soon_threadsafe``. The direct call, made off the event loop,
iterates the event's waiters while the loop may be adding one:
"RuntimeError: deque mutated during iteration" (seen with the live updater,
a replay and button callbacks pushing at once). The call through
``call_soon_threadsafe`` alone wakes the sender, so off the loop the direct
call is skipped here; on the loop it runs as before. Nothing in Viser reads
the event's flag synchronously (only ``await message_event.wait()``).
"""
from __future__ import annotations

import asyncio


def make_event_thread_safe(event: asyncio.Event) -> None:
    """Make ``event.set()`` a no-op off its event loop (see the module docstring); idempotent."""
    if getattr(event, "_set_on_loop_only", False):
        return
    loop_set = event.set

    def set_on_loop_only() -> None:
        try:
            asyncio.get_running_loop()
        except RuntimeError:
            return  # off the loop: the call_soon_threadsafe(set) that Viser makes next wakes the waiters
        loop_set()

    event.set = set_on_loop_only
    event._set_on_loop_only = True


def protect_client(client) -> None:
    """Apply the workaround to the message buffer of one Viser client (and the server's broadcast one)."""
    connection = getattr(client, "_websock_connection", None)
    if connection is not None:
        make_event_thread_safe(connection.get_message_buffer().message_event)


def protect_server(server) -> None:
    websock = getattr(server, "_websock_server", None)
    if websock is not None:
        make_event_thread_safe(websock.get_message_buffer().message_event)
