"""Child process for the goal-timeout test: an EvaluateKinematics server that never finishes.

``stalling_sim.py NAMESPACE GOALS_FILE``: the backend's empty probe goal is answered at once;
a goal with individuals has its size appended to GOALS_FILE and then hangs (the whole node
stalls, as a frozen instance does). SIGTERM ends it at once.
"""

import signal
import sys
import time
from pathlib import Path

import rclpy
from rclpy.action import ActionServer

from flap_msgs.action import EvaluateKinematics


def main() -> int:
    """Serve ``NAMESPACE/evaluate`` until SIGTERM."""
    namespace, goals_file = sys.argv[1], Path(sys.argv[2])

    def execute(handle):  # noqa: ANN001, ANN202 - rclpy callback
        n = len(handle.request.individuals)
        if n:
            with goals_file.open('a') as out:
                out.write(f'{n}\n')
            while True:
                time.sleep(3600)
        handle.succeed()
        return EvaluateKinematics.Result(results=[])

    rclpy.init()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    node = rclpy.create_node('stalling_sim', namespace=namespace)
    ActionServer(node, EvaluateKinematics, 'evaluate', execute)
    try:
        rclpy.spin(node)
    except BaseException:  # noqa: BLE001 - SIGINT ends the helper
        pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
