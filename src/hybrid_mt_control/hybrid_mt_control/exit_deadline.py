"""A deadline on a node process's middleware teardown that holds even while C++ holds the GIL.

Why: Fast DDS 2.14 (the one Jazzy ships) can spin forever in ``DomainParticipant::set_listener``
while rmw deletes the participant (the last ``destroy_node``): it waits for a discovery callback
to end with a deadline that overflows, so it busy-loops instead of blocking (eProsima/Fast-DDS
#6513), and here the callback never ended. Measured: 1 node exit in about 500 (101 graph stops);
gdb showed the main thread in that loop with no Fast DDS thread left; it is the "node that does
not exit after SIGINT" of docs/graph.md. The loop runs inside rclpy's binding with the GIL held, so
no Python thread or signal handler can end it: both timers here are native.

At ``seconds`` faulthandler (its own C thread) writes every thread's Python stack to stderr with
the reason, and a POSIX timer whose notification thread calls ``_exit(status)`` ends the process
soon after. By then everything of the node's own is done (its loop has ended, its executor is shut
down); only the participant's goodbye to its peers is lost, and they drop it when its lease runs
out.
"""

from __future__ import annotations

import ctypes
import faulthandler
import sys

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1
REPORT_LEAD_S = 0.2  # the stack report comes this long before the exit


class _Sigevent(ctypes.Structure):
    # struct sigevent on Linux (64 bytes): sigval, signo, notify, then the SIGEV_THREAD pair.
    _fields_ = [
        ("sigev_value", ctypes.c_void_p),
        ("sigev_signo", ctypes.c_int),
        ("sigev_notify", ctypes.c_int),
        ("sigev_notify_function", ctypes.c_void_p),
        ("sigev_notify_attributes", ctypes.c_void_p),
        ("_pad", ctypes.c_int * 8),
    ]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


def arm_exit_deadline(seconds: float, status: int = 0) -> None:
    """End the process with ``status`` if it is still alive ``seconds`` from now; its Python stacks
    go to stderr first. Raises OSError if the timer cannot be created."""
    if not seconds > REPORT_LEAD_S:
        raise ValueError(f"exit deadline {seconds} s: must exceed {REPORT_LEAD_S} s")
    sys.stdout.flush()
    sys.stderr.flush()
    faulthandler.dump_traceback_later(seconds - REPORT_LEAD_S, repeat=False, exit=False)
    libc = ctypes.CDLL(None, use_errno=True)
    event = _Sigevent(
        sigev_value=status or None,  # _exit's int argument is the low half of sigval
        sigev_notify=_SIGEV_THREAD,
        sigev_notify_function=ctypes.cast(libc._exit, ctypes.c_void_p).value,
    )
    timer = ctypes.c_void_p()
    if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        raise OSError(ctypes.get_errno(), "timer_create for the exit deadline failed")
    whole = int(seconds)
    spec = _Itimerspec(it_value=_Timespec(whole, int((seconds - whole) * 1e9)))
    if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
        raise OSError(ctypes.get_errno(), "timer_settime for the exit deadline failed")
