"""Message definitions: the ROS 2 Jazzy typestore the codecs decode."""
from __future__ import annotations

from typing import Any


def jazzy_typestore() -> Any:
    """A new rosbags typestore of the ROS 2 Jazzy message types."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)
