"""The typestore every bag of the workspace is written with: ROS 2 Jazzy plus flap_msgs.

One lookup rule for the flap_msgs definitions: the ``share/flap_msgs/msg`` directory of the
running prefix (the venv that ``scripts/setup.sh`` builds), else of the first
``AMENT_PREFIX_PATH`` entry that has one (a colcon workspace), else the package's source tree
(``src/flap_msgs/msg``). Every ``.msg`` file there is registered. rosbags embeds each
definition in the MCAP file it writes, so a reader (``rosbags.highlevel.AnyReader``) needs no
typestore of its own. Uses rosbags only (no rclpy).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

#: The message package whose definitions are registered from its .msg files.
MSG_PACKAGE = 'flap_msgs'


def msg_dir_candidates(package: str = MSG_PACKAGE) -> list[Path]:
    """Where ``package``'s .msg files are looked for, in order (existing or not)."""
    prefixes = [Path(sys.prefix)]
    prefixes += [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    candidates = [prefix / 'share' / package / 'msg' for prefix in prefixes]
    candidates.append(Path(__file__).resolve().parents[2] / package / 'msg')
    return candidates


def msg_dir(package: str = MSG_PACKAGE) -> Path:
    """The first candidate directory holding ``package``'s .msg files.

    Raises ``FileNotFoundError`` naming every place looked at when none does."""
    candidates = msg_dir_candidates(package)
    for path in candidates:
        if path.is_dir() and any(path.glob('*.msg')):
            return path
    raise FileNotFoundError(f'no .msg files of {package} in any of '
                            f'{", ".join(str(p) for p in candidates)} (run scripts/setup.sh)')


def make_typestore(package: str = MSG_PACKAGE) -> Typestore:
    """A Jazzy typestore with every message of ``package`` registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(msg_dir(package).glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'),
                                        f'{package}/msg/{path.stem}'))
    store.register(types)
    return store
