"""Start and stop the real servers the tests talk to, on free loopback ports."""

from __future__ import annotations

import json
import socket
import subprocess
import time
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def answers(url: str) -> bool:
    """True when *url* answers 200 (any error or other status: not yet)."""
    try:
        with urllib.request.urlopen(url, timeout=2) as response:
            return bool(response.status == 200)
    except OSError:
        return False


def await_sparql_workers(url: str, count: int, timeout: float = 60) -> None:
    """Wait until ``semkg serve`` at *url* reports *count* live SPARQL workers.

    Raises ``AssertionError`` when they are not back within *timeout* seconds.
    """
    deadline = time.monotonic() + timeout
    while True:
        with urllib.request.urlopen(url + "/health", timeout=2) as response:
            if int(json.load(response)["sparql_workers"]) >= count:
                return
        if time.monotonic() > deadline:
            raise AssertionError("the SPARQL workers did not come back")
        time.sleep(0.1)


@contextmanager
def running(
    command: Sequence[str],
    ready: Callable[[], bool],
    *,
    timeout: float,
    env: dict[str, str] | None = None,
) -> Iterator[subprocess.Popen[bytes]]:
    """Run *command* until the block ends; wait until *ready()* first.

    Raises ``RuntimeError`` with the server's stderr when it exits early or
    is not ready within *timeout* seconds. The process is terminated (then
    killed) afterwards whatever happens.
    """
    process = subprocess.Popen(
        list(command), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env
    )
    try:
        deadline = time.monotonic() + timeout
        while not ready():
            if process.poll() is not None:
                stderr = process.stderr.read().decode() if process.stderr else ""
                raise RuntimeError(f"{command[0]} exited early: {stderr[:500]}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{command[0]} was not ready within {timeout:.0f} s")
            time.sleep(0.1)
        yield process
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        if process.stderr is not None:
            process.stderr.close()
