"""Fixtures of the CLI tests: ``armctl`` in a real terminal (a detached tmux session)."""

from __future__ import annotations

import shlex
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.helpers import Tmux, command_line, config


@pytest.fixture
def terminal() -> Iterator[Callable[..., Tmux]]:
    """Factory: ``tmux = terminal(name, stderr_to=None)`` runs ``armctl teleop wx250s`` in a fresh tmux session
    (stderr into the file ``stderr_to`` if given); every session is closed afterwards. Skips where tmux is
    missing."""
    if shutil.which("tmux") is None:
        pytest.skip("tmux is not installed (apt-get install tmux): the real-terminal teleop test needs it")
    sessions: list[Tmux] = []

    def start(name: str, stderr_to: Path | None = None) -> Tmux:
        # after armctl exits, print its exit code and whether the terminal is back in canonical, echoing mode
        # (the shell traps SIGINT so that Ctrl-C ends only armctl, whose exit code it then reports)
        redirect = "" if stderr_to is None else f" 2>{shlex.quote(str(stderr_to))}"
        script = (
            f"trap : INT; {shlex.join([*command_line(), 'teleop', config('wx250s')])}{redirect}; "
            "echo teleop-exit=$?; "
            "echo tty: $(stty -a | tr ' ;' '\\n\\n' | grep -x -e icanon -e -icanon -e echo -e -echo) "
            "tty-end; sleep 60"
        )
        session = Tmux(name, script)
        sessions.append(session)
        return session

    yield start
    for session in sessions:
        session.close()
