"""Stopping a long command cleanly: Ctrl-C and SIGTERM, and what the command kept.

A command's long work runs inside :func:`keeping` blocks, each with a function that says what of
that work is on disk (``"12 of 45 demonstrations in DIR"``); when the command is interrupted,
:func:`kept` lists what those functions said as the blocks unwound, so the command's last line
names exactly what was kept and where, and says "nothing" only when nothing was.

:func:`handle_signals` (the ``bimode-edu`` command installs it) makes SIGTERM end a command as
Ctrl-C does, and remembers that a stop was asked for: a ``KeyboardInterrupt`` raised where
Python cannot pass it on (a weakref callback, a ``__del__``) would otherwise be swallowed with an
"Exception ignored" notice and the work would go on; :func:`check`, called by the long loops
(the worker pool, training, simulation), raises it again, and the notice is not printed.

Once a command's work has ended (:func:`work_done`), a stop cannot interrupt it any more: in the
``bimode-edu`` process (``handle_signals(process=True)``) it ends the process at once with the
command's own exit code and one line saying that the work had ended and what it wrote is complete,
until the process is gone (:func:`exit_after_cleanup` skips the interpreter's teardown of torch
and MuJoCo, where a signal would otherwise kill it silently with -15).
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

_describers: list[Callable[[], str | None]] = []  # the keeping blocks now open, outermost first
_kept: list[str] = []  # what the blocks that ended said they left on disk
_stop: list[int] = []  # the signal that asked this process to stop, once one did
_command: list[bool] = []  # non-empty while a command runs under handle_signals
_done: list[tuple[str, int]] = []  # (the command, its exit code) once its work has ended
_process: list[bool] = []  # non-empty once handle_signals(process=True) has run: the CLI process


@contextmanager
def keeping(describe: Callable[[], str | None]) -> Iterator[None]:
    """Run the block; when it ends (finished or interrupted) record ``describe()``: what it left
    on disk, or None for nothing new. Inside a block whose ``describe`` is :func:`covering`,
    the inner blocks' words are not recorded: the outer one speaks for them. Outside a command
    (:func:`handle_signals`: in a notebook or a script) nothing is recorded and nothing is kept
    alive."""
    if not _command:
        yield
        return
    covered = any(_covers_inner(d) for d in _describers)
    _describers.append(describe)
    try:
        yield
    finally:
        _describers.pop()
        if not covered:
            try:
                text = describe()
            except Exception as err:  # what was kept must not hide why the command stopped
                text = f"(could not tell what was kept: {type(err).__name__}: {err})"
            if text:
                _kept.append(text)


def _covers_inner(describe) -> bool:
    return getattr(describe, "covers_inner", False)


def covering(describe: Callable[[], str | None]) -> Callable[[], str | None]:
    """Mark ``describe`` as speaking for every :func:`keeping` block opened inside its own."""
    describe.covers_inner = True  # type: ignore[attr-defined]
    return describe


def kept() -> list[str]:
    """What this command's finished or interrupted blocks left on disk, in the order they ended."""
    return list(_kept)


def reset() -> None:
    """Forget what earlier commands of this process kept and any stop they were asked for."""
    _kept.clear()
    _stop.clear()
    _done.clear()


def work_done(command: str, code: int) -> None:
    """Say that ``command``'s work has ended with exit ``code`` (its files written, its last line
    printed): from now on a stop does not interrupt anything, and says so."""
    _done[:] = [(command, code)]


def _stop_after_work(signum: int) -> None:
    """A stop that came after the work had ended: in the CLI process, one line and the command's
    own exit code at once; elsewhere (a test calling ``main``) only remembered."""
    if not _process:
        _on_signal_seen(signum)
        return
    command, code = _done[-1]
    _flush()
    line = (
        f"\n{command}: {signal.Signals(signum).name} came after its work had ended; "
        "everything it wrote is complete\n"
    )
    try:
        os.write(2, line.encode())
    except OSError:
        pass
    os._exit(code)


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # a closed pipe or stream
            pass


def exit_after_cleanup(code: Callable[[], int]) -> None:
    """Register the CLI process's last exit step: once every other exit handler has run (the
    worker pools' and multiprocessing's clean-up), flush and end the process with ``code`` at
    once, skipping the interpreter's teardown of torch and MuJoCo (tenths of a second in which a
    signal would end the process with -15 and no word). ``code()`` is the exit code then. Exit
    handlers run last-registered first, so this is registered as the process starts."""

    def last() -> None:
        _flush()
        os._exit(code())

    atexit.register(last)


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM asked this process to stop (under :func:`handle_signals`)."""
    return bool(_stop)


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a stop was asked for: the long loops call this, so that an
    interrupt swallowed somewhere Python could not raise it still ends the work at once."""
    if _stop:
        raise KeyboardInterrupt


def _on_signal_seen(signum: int) -> None:
    """Remember that ``signum`` asked this process to stop."""
    _stop.append(signum)


def _on_signal(signum, frame) -> None:
    if _done:
        _stop_after_work(signum)
        return
    _on_signal_seen(signum)
    raise KeyboardInterrupt


def _quiet_unraisable(hook) -> Callable:
    def unraisable(args) -> None:
        if _stop and isinstance(args.exc_value, KeyboardInterrupt):
            return  # the interrupt was swallowed in a callback; check() raises it again
        hook(args)

    return unraisable


@contextmanager
def handle_signals(process: bool = False) -> Iterator[None]:
    """Within the block: SIGINT and SIGTERM raise ``KeyboardInterrupt`` and are remembered
    (:func:`check`), and an interrupt Python swallowed prints no "Exception ignored" notice.

    ``process``: the block is the ``bimode-edu`` process's whole command, so the handlers stay
    after it, until the process exits: a stop after :func:`work_done` gets its line and the
    command's exit code rather than a silent -15. Otherwise (a test or a script calling ``main``)
    the previous handlers come back when the block ends."""
    reset()
    if process:
        _process.append(True)
    previous = {
        s: signal.signal(s, _on_signal)
        for s in (signal.SIGINT, signal.SIGTERM)
        # a signal this process was started deaf to (a background job's SIGINT, nohup) stays so
        if signal.getsignal(s) is not signal.SIG_IGN
    }
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet_unraisable(hook)
    _command.append(True)
    try:
        yield
    finally:
        _command.pop()
        if not process:
            for s, handler in previous.items():
                signal.signal(s, handler)
        sys.unraisablehook = hook
