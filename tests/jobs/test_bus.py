"""The in-process event bus: a publish between a reader's query and its wait is not missed."""

import asyncio
import time

from server.jobs.bus import EventBus


async def test_a_publish_before_the_wait_returns_at_once() -> None:
    bus = EventBus()
    seen = bus.version(5)
    bus.publish(5)  # lands after the reader's query, before its wait
    t0 = time.perf_counter()
    await bus.wait(5, timeout=2.0, seen=seen)
    assert time.perf_counter() - t0 < 0.1


async def test_a_wait_wakes_on_publish_and_times_out_otherwise() -> None:
    bus = EventBus()
    waiter = asyncio.create_task(bus.wait(1, timeout=2.0, seen=bus.version(1)))
    await asyncio.sleep(0.05)
    bus.publish(1)
    await asyncio.wait_for(waiter, 0.5)
    t0 = time.perf_counter()
    await bus.wait(2, timeout=0.2, seen=bus.version(2))
    assert time.perf_counter() - t0 >= 0.19
