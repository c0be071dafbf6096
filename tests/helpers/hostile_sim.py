"""Child process for the wire tests: an EvaluateKinematics server that answers with bad results.

``hostile_sim.py NAMESPACE MODE GOALS_FILE``: every goal succeeds at once with one result per
individual, spoilt according to MODE (``nan_speed``, ``inf_power``, ``unknown_status``,
``short``: one result fewer than the goal's individuals). The size of every non-empty goal is
appended to GOALS_FILE, so a test can see that the server was sent a chunk.
"""

import math
import sys
from pathlib import Path

import rclpy
from rclpy.action import ActionServer

from flap_msgs.action import EvaluateKinematics
from flap_msgs.msg import EvaluationResult

MODES = ('nan_speed', 'inf_power', 'unknown_status', 'short')


def spoilt_results(n: int, mode: str) -> list[EvaluationResult]:
    """``n`` plausible invalid results with one defect (``mode``)."""
    results = [EvaluationResult(violation=1000.0, status=EvaluationResult.STATUS_INVALID,
                                reason='hostile') for _ in range(n)]
    if not results:  # the backend's empty probe goal gets an honest empty answer
        return results
    if mode == 'nan_speed':
        results[0].speed = math.nan
    elif mode == 'inf_power':
        results[-1].power = math.inf
    elif mode == 'unknown_status':
        results[-1].status = 7
    elif mode == 'short':
        results.pop()
    return results


def main() -> int:
    """Serve ``NAMESPACE/evaluate`` until SIGINT/SIGTERM."""
    namespace, mode, goals_file = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    if mode not in MODES:
        print(f'mode must be one of {MODES}, got {mode!r}', file=sys.stderr)
        return 2

    def execute(handle):  # noqa: ANN001, ANN202 - rclpy callback
        n = len(handle.request.individuals)
        if n:
            with goals_file.open('a') as out:
                out.write(f'{n}\n')
        handle.succeed()
        return EvaluateKinematics.Result(results=spoilt_results(n, mode))

    rclpy.init()
    node = rclpy.create_node('hostile_sim', namespace=namespace)
    ActionServer(node, EvaluateKinematics, 'evaluate', execute)
    try:
        rclpy.spin(node)
    except BaseException:  # noqa: BLE001 - SIGINT/SIGTERM end the helper
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
