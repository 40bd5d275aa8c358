"""Ctrl-C stops every command within a second or two, with one line and exit status 130.

Every file a command writes goes through an atomic write, which holds `jaxtruck.io.WRITING`;
nothing else needs cleaning up. So on SIGINT the Python handler prints the line and ends the
process at once, unless the main thread is inside a write: then it raises
`KeyboardInterrupt`, the write removes its temporary file, and `main` prints the line. (A
`KeyboardInterrupt` raised anywhere else could land in a callback that swallows it, such as
JAX's garbage-collection hook.) Python runs the handler only when the main thread next runs
Python code, which a compiled solve (minutes of XLA) does not do; so the signal also wakes a
watcher thread (through `signal.set_wakeup_fd`) that, if the process still runs `grace`
seconds later, waits for a write in progress to finish, prints the line and ends the process.
The paper's runner, which has worker processes and a staging folder to clean up, gets
`KeyboardInterrupt` instead, and a longer grace.
"""

import os
import signal
import socket
import sys
import threading
import time


MESSAGE = "jaxtruck: interrupted (Ctrl-C); files written before it are complete, nothing " \
          "else was written"

_handled = threading.Event()
_active = threading.Event()  # a command is running (between `install` and `uninstall`)
_installed: list[float] = []  # the grace of the watcher running in this process
_previous: list = []  # the SIGINT handler before `install`


def uninstall() -> None:
    """The command has ended: the previous SIGINT handler again, the watcher idle."""
    _active.clear()
    if _previous and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _previous.pop())


def handled() -> None:
    """The main thread has taken the interrupt (and prints the line itself)."""
    _handled.set()


def _exit_now(signum, frame) -> None:
    from ..io import WRITING

    # the main thread is inside a write: let it remove its temporary file and return
    if WRITING._is_owned():  # pyright: ignore[reportAttributeAccessIssue]  (CPython RLock)
        raise KeyboardInterrupt
    _handled.set()
    sys.stdout.flush()
    print(MESSAGE, file=sys.stderr, flush=True)
    os._exit(130)


def install(grace: float = 1.0, cleanup: bool = False) -> None:
    """Watch for SIGINT (main thread only; a no-op elsewhere; the watcher once per process).
    `cleanup`: the command cleans up on `KeyboardInterrupt` itself (the paper's runner)."""
    _handled.clear()
    if threading.current_thread() is not threading.main_thread():
        return
    _previous[:] = [signal.signal(signal.SIGINT,
                                  signal.default_int_handler if cleanup else _exit_now)]
    _active.set()
    if _installed:
        _installed[0] = grace
        return
    try:
        reader, writer = socket.socketpair()
        writer.setblocking(False)
        signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    except (ValueError, OSError):  # not the main interpreter, or no sockets
        return
    _installed.append(grace)
    threading.Thread(target=_watch, args=(reader, writer), daemon=True,
                     name="jaxtruck-interrupt").start()


def _watch(reader, writer) -> None:  # (`writer` held: the wakeup socket stays open)
    from ..io import WRITING

    while True:
        try:
            data = reader.recv(64)
        except OSError:
            return
        if not data:
            return
        if signal.SIGINT not in data or not _active.is_set():
            continue
        deadline = time.monotonic() + _installed[0]
        while time.monotonic() < deadline and not _handled.is_set() and _active.is_set():
            time.sleep(0.05)
        with WRITING:  # let a file being written finish
            if _handled.is_set() or not _active.is_set():
                continue
            sys.stdout.flush()
            print(MESSAGE, file=sys.stderr, flush=True)
            os._exit(130)
