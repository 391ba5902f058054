"""What the conformance kit's command line and its checks share, ROS-free: exit statuses, the
driver's defaults, the clock modes, the usage error and the choice of ROS domains."""

from __future__ import annotations

import os

EXIT_PASSED = 0
EXIT_FAILED = 1
EXIT_USAGE = 2

#: ROS domain ids usable on Linux. Fast DDS (RTPS) maps domain d to UDP ports 7400 + 250 d + ...:
#: above 232 they pass 65535, and 102..214 fall into Linux's ephemeral port range (32768..60999),
#: where they may collide with ports the kernel hands out.
VALID_DOMAIN_RANGES = ((0, 101), (215, 232))
DEFAULT_NODE_NAME = "pci8134_sim"  # the launch file's name for the driver node, whatever its exe
DEFAULT_STARTUP_TIMEOUT_S = 30.0
CLOCK_MODES = {
    "both": ("lockstep", "realtime"),
    "lockstep": ("lockstep",),
    "realtime": ("realtime",),
}


class UsageError(Exception):
    """A bad argument: reported as one line, exit status 2."""


def valid_domain(domain_id: int) -> bool:
    return any(lo <= domain_id <= hi for lo, hi in VALID_DOMAIN_RANGES)


def user_domain(environ=os.environ) -> int:
    """The domain of the user's own ROS programs: ROS_DOMAIN_ID, 0 when unset or unreadable."""
    try:
        return int(environ.get("ROS_DOMAIN_ID", "") or 0)
    except ValueError:
        return 0


def candidate_domains(pid: int, avoid_domain: int, attempt: int = 0) -> list[int]:
    """Every valid domain except ``avoid_domain`` (the user's) and 0 (the default domain, where
    any unconfigured ROS program is), in the order a check tries them: from a place derived from
    the pid and the attempt, so that parallel checks and successive sessions of one check spread
    over the range instead of all asking for the same domain first."""
    domains = [
        d
        for lo, hi in VALID_DOMAIN_RANGES
        for d in range(lo, hi + 1)
        if d not in (0, avoid_domain)
    ]
    # 7919 is a prime above any count of domains: consecutive pids never start at one place.
    first = (pid * 7919 + attempt) % len(domains)
    return domains[first:] + domains[:first]
