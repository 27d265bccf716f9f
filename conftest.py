"""Session-wide test set-up: a private ROS 2 domain on this host.

Every pytest session takes a ROS_DOMAIN_ID nobody else on the machine holds
(a lock file per id) and keeps DDS discovery on localhost, before any test
imports rclpy, so parallel runs never see each other.
"""

import fcntl
import os
from pathlib import Path

_LOCK_DIR = Path("/tmp/sdar-ros-domains")


def _claim_domain() -> tuple[int, object]:
    _LOCK_DIR.mkdir(exist_ok=True)
    for domain in range(11, 101):
        handle = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError("no free ROS_DOMAIN_ID in 11..100 on this host")


_DOMAIN, _DOMAIN_LOCK = _claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MUJOCO_GL", "egl")
