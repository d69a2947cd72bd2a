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
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

_describers: list[Callable[[], str | None]] = []  # the keeping blocks now open, outermost first
_kept: list[str] = []  # what the blocks that ended said they left on disk
_stop: list[int] = []  # the signal that asked this process to stop, once one did
_command: list[bool] = []  # non-empty while a command runs under handle_signals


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
    _on_signal_seen(signum)
    raise KeyboardInterrupt


def _quiet_unraisable(hook) -> Callable:
    def unraisable(args) -> None:
        if _stop and isinstance(args.exc_value, KeyboardInterrupt):
            return  # the interrupt was swallowed in a callback; check() raises it again
        hook(args)

    return unraisable


@contextmanager
def handle_signals() -> Iterator[None]:
    """Within the block: SIGINT and SIGTERM raise ``KeyboardInterrupt`` and are remembered
    (:func:`check`), and an interrupt Python swallowed prints no "Exception ignored" notice."""
    reset()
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
        for s, handler in previous.items():
            signal.signal(s, handler)
        sys.unraisablehook = hook
