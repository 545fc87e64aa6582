"""Ctrl-C (and the stop signals handled like it) inside compiled code.

Python runs a signal's handler between bytecodes. When the signal arrives while a numba-compiled function runs,
the handler's :class:`KeyboardInterrupt` is raised as the compiled call returns, and CPython reports it as a
:class:`SystemError` ("returned a result with an exception set") caused by the interrupt: every ``except
KeyboardInterrupt`` that brakes the arm or keeps a recording would miss it. :func:`interruptible` calls a compiled
function so that the interrupt is raised as itself.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["interruptible", "InterruptibleKernels"]

F = TypeVar("F", bound=Callable[..., Any])


def interruptible(kernel: F) -> F:
    """``kernel`` wrapped so that a :class:`KeyboardInterrupt` raised while it ran comes out as itself, not as the
    :class:`SystemError` CPython makes of it; any other error is left as it is."""

    @functools.wraps(kernel)
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            return kernel(*args, **kwargs)
        except SystemError as exc:
            if isinstance(exc.__cause__, KeyboardInterrupt):
                raise exc.__cause__ from None
            raise

    return call  # type: ignore[return-value]


class InterruptibleKernels:
    """A module of compiled functions seen through :func:`interruptible` (each wrapped once, on first use)."""

    def __init__(self, module: Any) -> None:
        self._module = module

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._module, name)
        if callable(value):
            value = interruptible(value)
        setattr(self, name, value)
        return value
