"""The run's bag: one flap_msgs/msg/Generation per generation on /optimizer/generation (MCAP).

Written with rosbags (no rclpy needed) from the run's generation journal, so a run killed and
resumed still gets one complete, valid bag. The bag follows rosbag2's layout: a directory
``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml`` (the run's is ``bag/``,
``flap_optimizer.core.archive.BAG_NAME``, as a flight recorder's is). The typestore is
``flap_sim.bagtypes.make_typestore``, and rosbags embeds the definitions in the MCAP file:
readers such as ``rosbags.highlevel.AnyReader`` need no registration.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer

from flap_optimizer.core.archive import read_journal
from flap_sim.bagtypes import make_typestore

TOPIC = '/optimizer/generation'
MSGTYPE = 'flap_msgs/msg/Generation'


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
    """(Re)write the bag directory ``bag`` from ``journal``; return the number of messages.

    The bag holds ``<bag.name>_0.mcap`` and ``metadata.yaml``. The whole journal is read and
    checked first: a corrupt one raises ``ValueError`` and leaves an existing bag as it was.
    The new bag is written beside ``bag`` and moved into place only once complete."""
    records = read_journal(journal)
    bag = Path(bag)
    tmp = bag.with_name(f'.{bag.name}.writing')
    if tmp.exists():
        shutil.rmtree(tmp)
    ts = make_typestore()
    count = 0
    with Writer(tmp, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(TOPIC, MSGTYPE, typestore=ts)
        for record in records:
            msg = generation_message(ts, record)
            stamp_ns = int(record.get('stamp_ns', 1_000_000_000 * int(record['generation'])))
            writer.write(conn, stamp_ns, ts.serialize_cdr(msg, MSGTYPE))
            count += 1
    _rename_storage_file(tmp, f'{tmp.name}.mcap', f'{bag.name}_0.mcap')
    if bag.exists():
        shutil.rmtree(bag)
    tmp.rename(bag)
    return count


def _rename_storage_file(bag: Path, old: str, new: str) -> None:
    """Rename the single storage file of ``bag`` from ``old`` to ``new``, in metadata.yaml too."""
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    info = meta['rosbag2_bagfile_information']
    info['relative_file_paths'] = [new if p == old else p for p in info['relative_file_paths']]
    for entry in info.get('files') or []:
        if entry['path'] == old:
            entry['path'] = new
    (bag / old).rename(bag / new)
    meta_path.write_text(yaml.safe_dump(meta, default_flow_style=False, sort_keys=False),
                         encoding='utf-8')
