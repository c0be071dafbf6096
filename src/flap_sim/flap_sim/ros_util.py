"""Small rclpy helpers shared by the flap nodes: the Jazzy ``main()`` pattern."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None,
             executor_factory: Callable[[], Executor] = SingleThreadedExecutor) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM, clean up; return an exit code.

    A node whose constructor raises ``ValueError`` (invalid parameters) exits with code 2 after
    logging the message, which names the parameter and its allowed range. ``executor_factory``
    builds the executor (e.g. a MultiThreadedExecutor for a node serving a long action).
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
