"""The run's bag follows rosbag2's layout and reads back with rosbags' AnyReader."""

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from flap_optimizer.bag import MSGTYPE, TOPIC, write_generation_bag
from flap_optimizer.core.archive import BAG_NAME, JOURNAL_NAME, GenerationJournal


def _journal(tmp_path, generations):
    journal = GenerationJournal(tmp_path / JOURNAL_NAME)
    for g in generations:
        journal.append({'generation': g, 'experiment': 'max_speed', 'run': 0,
                        'evaluations': 4 * g, 'genes': np.full((2, 8), 0.1 * g),
                        'speed': np.array([10.0, 11.0 + g]), 'power': np.array([50.0, 60.0]),
                        'violation': np.zeros(2), 'hypervolume': 0.01 * g,
                        'stamp_ns': 1_000_000_000 * g})
    journal.flush()
    journal.close()
    return tmp_path / JOURNAL_NAME


def test_bag_directory_holds_name_0_mcap_and_metadata(tmp_path):
    bag = tmp_path / BAG_NAME
    assert write_generation_bag(_journal(tmp_path, [1, 2, 3]), bag) == 3
    assert sorted(p.name for p in bag.iterdir()) == [f'{BAG_NAME}_0.mcap', 'metadata.yaml']
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [f'{BAG_NAME}_0.mcap']
    assert [f['path'] for f in info['files']] == [f'{BAG_NAME}_0.mcap']
    assert info['message_count'] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == [BAG_NAME, JOURNAL_NAME]
    with AnyReader([bag]) as reader:
        assert [(c.topic, c.msgtype) for c in reader.connections] == [(TOPIC, MSGTYPE)]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [m.generation for m in msgs] == [1, 2, 3]
    assert list(msgs[-1].speed) == [10.0, 14.0] and len(msgs[-1].genes) == 16


def test_rewriting_replaces_the_bag(tmp_path):
    bag = tmp_path / BAG_NAME
    write_generation_bag(_journal(tmp_path, [1, 2, 3]), bag)
    (tmp_path / JOURNAL_NAME).unlink()
    assert write_generation_bag(_journal(tmp_path, [1]), bag) == 1
    assert sorted(p.name for p in bag.iterdir()) == [f'{BAG_NAME}_0.mcap', 'metadata.yaml']
    with AnyReader([bag]) as reader:
        assert [reader.deserialize(raw, c.msgtype).generation
                for c, _, raw in reader.messages()] == [1]
