"""The ``optimizer`` node: NSGA-II runs over headless sim instances, generations published live.

Parameters: ``config_file`` (experiment spec YAML; required unless ``resume``), ``out_dir``
(required), ``resume`` (continue ``out_dir`` with its saved spec), ``instances`` (sim instances
to start, 0 = one per core), ``instances_namespaces`` (use running instances instead, e.g.
``['/sim0', '/sim1']``), and overrides ``population``, ``generations``, ``runs``,
``master_seed``, ``server_wait_s`` (0 = keep the spec's). Publishes flap_msgs/Generation on
/optimizer/generation. Exits when every run is done (or on SIGINT/SIGTERM, which set a
stop flag: after the last checkpointed generation, exit code 130; resume continues from there).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from flap_optimizer.core.backend import BackendUnavailable
from flap_optimizer.core.config import ExperimentConfig, load_config
from flap_optimizer.core.experiment import read_spec
from flap_optimizer.core.runner import Interrupted
from flap_optimizer.ros_environment import prepare_ros_environment
from flap_optimizer.ros_session import init_without_signal_handlers, run_session
from flap_sim.orchestrator import stop_on_signals


class OptimizerNode(Node):
    """Declares and validates the parameters; the run loop is ``ros_session.run_session``."""

    def __init__(self) -> None:
        super().__init__('optimizer')
        self.declare_parameter('config_file', '')
        self.declare_parameter('out_dir', '')
        self.declare_parameter('resume', False)
        self.declare_parameter('instances', 0)
        self.declare_parameter('instances_namespaces', [''])
        for name in ('population', 'generations', 'runs', 'master_seed'):
            self.declare_parameter(name, 0)
        self.declare_parameter('server_wait_s', 0.0)
        out = str(self.get_parameter('out_dir').value)
        if not out:
            raise ValueError('parameter out_dir is required')
        self.out_dir = Path(out)
        self.resume = bool(self.get_parameter('resume').value)
        names = [n for n in self.get_parameter('instances_namespaces').value if n]
        self.namespaces = names or None
        self.config = self._config()

    def _config(self) -> ExperimentConfig:
        wait_s = float(self.get_parameter('server_wait_s').value)
        overrides = {'evaluation__backend': 'ros',
                     'evaluation__instances': int(self.get_parameter('instances').value),
                     'evaluation__server_wait_s': wait_s if wait_s != 0.0 else None}
        if self.resume:
            return read_spec(self.out_dir).with_overrides(**overrides)
        path = str(self.get_parameter('config_file').value)
        if not path:
            raise ValueError('parameter config_file is required (or resume:=true)')
        for name, key in (('population', 'algorithm__population'),
                          ('generations', 'algorithm__generations'), ('runs', 'runs__runs'),
                          ('master_seed', 'runs__master_seed')):
            value = int(self.get_parameter(name).value)
            overrides[key] = value if value > 0 else None  # type: ignore[assignment]
        return load_config(path).with_overrides(**overrides)


def main(args: Sequence[str] | None = None) -> int:
    """Run the optimizer node until its runs are done."""
    try:
        note = prepare_ros_environment()
    except ValueError as err:
        print(f'optimizer: {err}', file=sys.stderr)
        return 2
    init_without_signal_handlers(list(args) if args is not None else None)
    node: OptimizerNode | None = None
    code = 0
    stop = threading.Event()
    try:
        with stop_on_signals(stop):  # SIGINT/SIGTERM set the flag the run loop checks
            node = OptimizerNode()
            if note:
                node.get_logger().info(note)
            summaries = run_session(node, node.config, node.out_dir, resume=node.resume,
                                    namespaces=node.namespaces, stop=stop)
            for s in summaries:
                node.get_logger().info(f'{s.directory}: {s.generations} generations, '
                                       f'HV {s.hypervolume:.5f}')
    except (Interrupted, KeyboardInterrupt, ExternalShutdownException):
        out = node.out_dir if node is not None else '?'
        rclpy.logging.get_logger('optimizer').warning(
            f'interrupted; finished generations are checkpointed: resume with resume:=true '
            f'out_dir:={out} (or flap resume {out})')
        code = 130
    except ValueError as err:
        rclpy.logging.get_logger('optimizer').fatal(str(err))
        code = 2
    except BackendUnavailable as err:
        rclpy.logging.get_logger('optimizer').fatal(str(err))
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
