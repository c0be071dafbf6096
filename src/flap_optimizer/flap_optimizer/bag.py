"""The run's bag: one flap_msgs/msg/Generation per generation on /optimizer/generation (MCAP).

Written with rosbags (no rclpy needed) from the run's generation journal, so a run killed and
resumed still gets one complete, valid bag. The Generation definition is registered from the
.msg text installed with flap_msgs, and rosbags embeds it in the MCAP file: readers such as
``rosbags.highlevel.AnyReader`` need no registration.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flap_optimizer.core.archive import read_journal

TOPIC = '/optimizer/generation'
MSGTYPE = 'flap_msgs/msg/Generation'


def generation_msg_path() -> Path:
    """The installed Generation.msg (ament index, else the venv share dir, else the source)."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('flap_msgs')) / 'msg' /
                          'Generation.msg')
    except Exception:  # noqa: BLE001 - ament index absent or package not installed
        pass
    candidates.append(Path(sys.prefix) / 'share' / 'flap_msgs' / 'msg' / 'Generation.msg')
    candidates.append(Path(__file__).resolve().parents[2] / 'flap_msgs' / 'msg' /
                      'Generation.msg')
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError('flap_msgs/msg/Generation.msg not found (run scripts/setup.sh)')


def typestore() -> Any:
    """A Jazzy typestore with flap_msgs/msg/Generation registered."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(generation_msg_path().read_text(), MSGTYPE))
    return ts


def generation_message(ts: Any, record: dict[str, Any]) -> Any:
    """A rosbags Generation message from a journal record."""
    cls = ts.types[MSGTYPE]
    return cls(generation=int(record['generation']), experiment=str(record['experiment']),
               run=int(record['run']), evaluations=int(record['evaluations']),
               genes=np.ascontiguousarray(record['genes'], dtype=np.float64).reshape(-1),
               speed=np.ascontiguousarray(record['speed'], dtype=np.float64),
               power=np.ascontiguousarray(record['power'], dtype=np.float64),
               violation=np.ascontiguousarray(record['violation'], dtype=np.float64),
               hypervolume=float(record['hypervolume']))


def write_generation_bag(journal: Path, bag: Path) -> int:
    """(Re)write ``bag`` from ``journal``; return the number of messages written.

    The whole journal is read and checked first: a corrupt one raises ``ValueError`` and
    leaves an existing bag as it was."""
    records = read_journal(journal)
    if bag.exists():
        shutil.rmtree(bag)
    ts = typestore()
    count = 0
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(TOPIC, MSGTYPE, typestore=ts)
        for record in records:
            msg = generation_message(ts, record)
            stamp_ns = int(record.get('stamp_ns', 1_000_000_000 * int(record['generation'])))
            writer.write(conn, stamp_ns, ts.serialize_cdr(msg, MSGTYPE))
            count += 1
    return count
