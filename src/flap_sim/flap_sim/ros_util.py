"""Small rclpy helpers shared by the flap nodes: the Jazzy ``main()`` pattern, worker threads.

Long work (an evaluation batch) runs on a plain worker thread and is awaited from a coroutine
callback (``await in_worker(...)``) on a SingleThreadedExecutor. The flap nodes do not use
rclpy's MultiThreadedExecutor: in the Jazzy wheels (rclpy 7.1.6) it re-submits every callback
that a pool thread has not started yet (ros2/rclpy#1452, fixed upstream in #1547), so its spin
thread busy-loops holding the GIL; measured here, the realtime sim then used 33-96 % of a core
and fell 100-350 ms behind wall time, long enough for a joint trajectory to run out.

Service and action clients first make a request until it is answered (``until_answered``,
``probe_action``): right after discovery a server can receive a request before it has matched
the client's response reader; Fast DDS then waits 100 ms and drops the response (the server
logs "failed to send response (timeout): client will not receive response") and the call
never completes. Once one answer has arrived the server has matched the reader for good, so
only the first request of a client needs to be idempotent and repeatable.

The controller and the recorder (subscriptions, publishers, timers: thousands of messages a
flight) and ``flap fly``'s own node (service clients too) spin on rclpy's EventsExecutor
(``run_node(..., events=True)``, ``events_executor``): its wait and dispatch are C++, where the
SingleThreadedExecutor rebuilds a wait set in Python for every callback; the demo's flight
stages took 15-30 % less time (docs/benchmarks.md, "The nodes' executors"). The sim node keeps
the SingleThreadedExecutor: on the Jazzy wheels' EventsExecutor (which has no guard
conditions) it once answered none of ``flap fly``'s requests; tried again later, a flight and
the node's own tests (its evaluate action's coroutine callback included) passed on it and its
CPU in a lockstep flight fell about a tenth, but that first failure is unexplained, so the node
every flight and evaluation goes through stays on the executor it was tested on.
``FLAP_EXECUTOR=single`` puts every node back on the SingleThreadedExecutor, and an rclpy
without the EventsExecutor (before 7.1.4) falls back to it by itself.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from flap_sim.orchestrator import stop_on_signals

__all__ = ['call_in_executor', 'in_worker', 'probe_action', 'run_node', 'stop_on_signals',
           'until_answered']


def in_worker(node: Node, pool: ThreadPoolExecutor, fn: Callable[..., Any], *args: Any,
              timeout_s: float | None = None) -> Future:
    """Run ``fn(*args)`` on ``pool``; return an rclpy Future to ``await`` in a callback.

    The node's executor is woken when the result (or exception) is set, so the awaiting
    coroutine resumes at once even on a node with no timers. ``timeout_s``: the Future fails
    with ``TimeoutError`` once that much wall time has passed without a result (a one-shot timer
    of the node), so an awaiting callback is bounded by wall time even though ``fn`` (a numba
    kernel) cannot be interrupted: ``fn`` runs on to its end on its thread and its result is
    dropped. The pool's next task waits for it.
    """
    future = Future(executor=node.executor)
    lock = threading.Lock()

    def settle(setter: Callable[[Any], None], value: Any) -> None:
        with lock:  # the worker and the timer race: the first one settles the Future
            if not future.done():
                setter(value)

    def work() -> None:
        try:
            value = fn(*args)
        except BaseException as err:  # noqa: BLE001 - handed to the awaiting coroutine
            settle(future.set_exception, err)
        else:
            settle(future.set_result, value)
        finally:
            executor = node.executor
            if executor is not None:
                executor.wake()

    if timeout_s is not None:
        def expire() -> None:
            timer.cancel()
            settle(future.set_exception, TimeoutError(
                f'{getattr(fn, "__name__", fn)} gave no result within {timeout_s:g} s'))

        timer = node.create_timer(max(timeout_s, 1e-3), expire)
        future.add_done_callback(lambda _: node.destroy_timer(timer))
    pool.submit(work)
    return future


def call_in_executor(executor: Executor, fn: Callable[..., Any], *args: Any,
                     timeout_s: float = 30.0) -> Any:
    """Run ``fn(*args)`` on ``executor``'s spin thread (rclpy clients are not thread-safe) and
    return its result; ``RuntimeError`` if it has not run within ``timeout_s``."""
    from flap_sim.orchestrator import wait_until

    task = executor.create_task(fn, *args)
    if not wait_until(task.done, timeout_s):
        raise RuntimeError(f'the executor did not run {fn} within {timeout_s:g} s')
    return task.result()


#: ``wait(predicate, timeout_s) -> bool``: True once ``predicate()`` holds (spinning as needed).
Wait = Callable[[Callable[[], bool], float], bool]


def until_answered(send: Callable[[], Future], wait: Wait, what: str, *,
                   timeout_s: float = 60.0, attempt_s: float = 2.0,
                   forget: Callable[[Future], None] | None = None) -> Any:
    """Make the (idempotent) request ``send()`` until one is answered; return the answer.

    Each attempt waits ``attempt_s``; an unanswered one is dropped with ``forget`` (e.g. a
    client's ``remove_pending_request``). Raises ``TimeoutError`` naming ``what`` after
    ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    tries = 0
    while True:
        tries += 1
        future = send()
        left = deadline - time.monotonic()
        if wait(future.done, max(0.0, min(attempt_s, left))):
            return future.result()
        if forget is not None:
            forget(future)
        if time.monotonic() >= deadline:
            raise TimeoutError(f'{what}: no answer to {tries} requests in {timeout_s:g} s')


def probe_action(submit: Callable[..., Future], client: Any, goal: Any, wait: Wait, what: str,
                 *, timeout_s: float = 300.0, attempt_s: float = 2.0,
                 result_attempt_s: float = 30.0) -> Any:
    """Send ``goal`` until accepted, then ask for its result until answered; return the result.

    ``goal`` must be harmless to run more than once. ``submit(fn, *args)`` calls ``fn`` where
    the client may be used (rclpy's ActionClient is not thread-safe) and returns its return
    value, a Future. Afterwards the server answers this client's goal and result requests.
    """
    deadline = time.monotonic() + timeout_s
    handle = until_answered(lambda: submit(client.send_goal_async, goal), wait,
                            f'{what}: goal', timeout_s=timeout_s, attempt_s=attempt_s)
    if handle is None or not handle.accepted:
        raise RuntimeError(f'{what}: probe goal rejected')
    return until_answered(lambda: submit(handle.get_result_async), wait, f'{what}: result',
                          timeout_s=max(1.0, deadline - time.monotonic()),
                          attempt_s=result_attempt_s)


def events_executor(context: Any = None) -> Executor | None:
    """rclpy's EventsExecutor (on ``context``, None: the default one), or None where it is
    missing or ``FLAP_EXECUTOR=single``."""
    if os.environ.get('FLAP_EXECUTOR', '') == 'single':
        return None
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return None
    return EventsExecutor(context=context)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None,
             events: bool = False) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM, clean up; return an exit code.

    A node whose constructor raises ``ValueError`` (invalid parameters) exits with code 2 after
    logging the message, which names the parameter and its allowed range. The node spins on a
    SingleThreadedExecutor (long work goes to a worker thread through ``in_worker``), or with
    ``events`` on the EventsExecutor where there is one (``events_executor``; the module
    docstring says which nodes may).

    Signals are handled here, not by rclpy: its handler shuts the context down under the
    executor and then raises KeyboardInterrupt wherever the main thread happens to be, e.g.
    inside the recorder's bag writer or inside an rclpy call, and a bag interrupted there was
    left unclosed (CI: a flight bag with no messages). Here SIGINT/SIGTERM only set a flag and
    wake the executor (``stop_on_signals``); the spin loop ends between callbacks, then the
    executor is shut down, the node destroyed (the recorder closes its bag) and the context
    shut down, in that order. A node with a ``drain(executor)`` method is given the executor
    first, to finish what is queued for it. A second signal during the cleanup is ignored.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    wake: list[Callable[[], None]] = []

    def wake_up() -> None:
        for trigger in wake:
            trigger()

    node: Node | None = None
    executor: Executor | None = None
    code = 0
    with stop_on_signals(threading.Event(), wake_up) as stop:
        try:
            node = factory()  # a signal meanwhile is kept and honoured once it is built
            executor = events_executor() if events else None
            if executor is None:
                executor = SingleThreadedExecutor()
                wake.append(node.create_guard_condition(lambda: None).trigger)
            else:
                wake.append(executor.wake)  # type: ignore[attr-defined]
            node.get_logger().info(f'spinning on {type(executor).__name__}')
            executor.add_node(node)
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.5)
        except ExternalShutdownException:
            pass
        except ValueError as err:
            rclpy.logging.get_logger('flap').fatal(str(err))
            code = 2
        finally:
            wake.clear()
            drain = getattr(node, 'drain', None)
            if executor is not None and callable(drain) and rclpy.ok():
                drain(executor)  # the node's queued work first (the recorder: what it received)
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code
