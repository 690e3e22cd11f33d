"""Every DDS participant the tests start, in this process or as a child, binds to
loopback only: config/fastdds_localhost.xml (Fast DDS 2.x reads the FASTRTPS_ name)."""

from __future__ import annotations

import os

from accompany_ros.core.params import config_dir

_PROFILE = str(config_dir() / "fastdds_localhost.xml")
for _name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
    os.environ.setdefault(_name, _PROFILE)
