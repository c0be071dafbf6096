"""``flap_sim.ros_util.in_worker(..., timeout_s=)``: a callback awaiting work on a worker thread
is bounded by wall time even when the work (a numba kernel) cannot be interrupted."""

import time
from concurrent.futures import ThreadPoolExecutor

import pytest


@pytest.mark.ros
def test_in_worker_deadline_bounds_the_wait_and_keeps_results_in_time():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from flap_sim.ros_util import in_worker

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('deadline_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pool = ThreadPoolExecutor(max_workers=1)
    outcome = {}

    async def awaiting(name, fn, *args, timeout_s):
        t0 = time.monotonic()
        try:
            outcome[name] = await in_worker(node, pool, fn, *args, timeout_s=timeout_s)
        except TimeoutError as err:
            outcome[name] = err
        outcome[name + '_s'] = time.monotonic() - t0

    try:
        slow = executor.create_task(awaiting, 'slow', time.sleep, 2.0, timeout_s=0.3)
        deadline = time.monotonic() + 10
        while not slow.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert isinstance(outcome['slow'], TimeoutError), outcome
        assert 'sleep gave no result within 0.3 s' in str(outcome['slow'])
        assert 0.3 <= outcome['slow_s'] < 1.5, outcome  # not the 2 s the work takes
        # in time: the result, and the timer is gone (no late exception)
        fast = executor.create_task(awaiting, 'fast', sum, [1, 2, 3], timeout_s=5.0)
        while not fast.done() and time.monotonic() < deadline + 10:
            executor.spin_once(timeout_sec=0.05)
        assert outcome['fast'] == 6 and outcome['fast_s'] < 5.0, outcome
        assert list(node.timers) == []  # both one-shot timers destroyed
    finally:
        pool.shutdown(wait=True)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
