"""The one typestore builder: Jazzy plus every flap_msgs message, one lookup rule."""

import sys
from pathlib import Path

import pytest

from flap_sim import bagtypes

SOURCE_MSGS = Path(__file__).resolve().parents[2] / 'flap_msgs' / 'msg'


def test_every_flap_msgs_message_and_jazzy_types_are_known():
    store = bagtypes.make_typestore()
    names = sorted(p.stem for p in SOURCE_MSGS.glob('*.msg'))
    assert names, SOURCE_MSGS
    for name in names:
        assert f'flap_msgs/msg/{name}' in store.fielddefs, name
    assert 'nav_msgs/msg/Odometry' in store.fielddefs


def test_lookup_order_prefix_then_ament_then_source(monkeypatch, tmp_path):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'ws'))
    got = bagtypes.msg_dir_candidates()
    assert got == [Path(sys.prefix) / 'share/flap_msgs/msg', tmp_path / 'ws/share/flap_msgs/msg',
                   SOURCE_MSGS]


def test_ament_prefix_is_used_when_the_running_prefix_has_none(monkeypatch, tmp_path):
    msg = tmp_path / 'ws' / 'share' / 'flap_msgs' / 'msg'
    msg.mkdir(parents=True)
    (msg / 'Only.msg').write_text('float64 value\n')
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'empty'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'ws'))
    assert bagtypes.msg_dir() == msg
    store = bagtypes.make_typestore()
    assert 'flap_msgs/msg/Only' in store.fielddefs
    assert 'flap_msgs/msg/Generation' not in store.fielddefs


def test_no_definitions_anywhere_is_one_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'empty'))
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    with pytest.raises(FileNotFoundError, match='no .msg files of no_such_pkg in any of'):
        bagtypes.make_typestore('no_such_pkg')
