"""Small rclpy helpers shared by the flap nodes: the Jazzy ``main()`` pattern, worker threads.

Long work (an evaluation batch) runs on a plain worker thread and is awaited from a coroutine
callback (``await in_worker(...)``) on a SingleThreadedExecutor. The flap nodes do not use
rclpy's MultiThreadedExecutor: in the Jazzy wheels (rclpy 7.1.6) it re-submits every callback
that a pool thread has not started yet (ros2/rclpy#1452, fixed upstream in #1547), so its spin
thread busy-loops holding the GIL; measured here, the realtime sim then used 33-96 % of a core
and fell 100-350 ms behind wall time, long enough for a joint trajectory to run out.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future


def in_worker(node: Node, pool: ThreadPoolExecutor, fn: Callable[..., Any], *args: Any
              ) -> Future:
    """Run ``fn(*args)`` on ``pool``; return an rclpy Future to ``await`` in a callback.

    The node's executor is woken when the result (or exception) is set, so the awaiting
    coroutine resumes at once even on a node with no timers.
    """
    future = Future(executor=node.executor)

    def work() -> None:
        try:
            future.set_result(fn(*args))
        except BaseException as err:  # noqa: BLE001 - handed to the awaiting coroutine
            future.set_exception(err)
        finally:
            executor = node.executor
            if executor is not None:
                executor.wake()

    pool.submit(work)
    return future


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None,
             executor_factory: Callable[[], Executor] = SingleThreadedExecutor) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM, clean up; return an exit code.

    A node whose constructor raises ``ValueError`` (invalid parameters) exits with code 2 after
    logging the message, which names the parameter and its allowed range. ``executor_factory``
    builds the executor (long work goes to a worker thread through ``in_worker``).
    """
    rclpy.init(args=args)
    node: Node | None = None
    executor: Executor | None = None
    code = 0
    try:
        try:
            node = factory()
            executor = executor_factory()
            executor.add_node(node)
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except ValueError as err:
            rclpy.logging.get_logger('flap').fatal(str(err))
            code = 2
        finally:
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    except RuntimeError as err:  # rclpy's RCLError: SIGTERM can invalidate the context mid-spin
        if rclpy.ok() and 'context is not valid' not in str(err):  # or during the cleanup
            raise
    return code
