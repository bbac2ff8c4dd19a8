"""How the benchmarks run semkg's command line: as an installed package does."""

from __future__ import annotations

import os
from pathlib import Path


def command_env(cache: Path | None) -> dict[str, str]:
    """The environment of a timed command: its bytecode written to and read
    from *cache*, as an installed package has it compiled (``pip install``
    does so), even where ``PYTHONDONTWRITEBYTECODE`` is set; ``None`` keeps
    this process's environment as it is. An editable install without a
    cache compiles every semkg module on every run (about 0.1 s)."""
    env = dict(os.environ)
    if cache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(cache)
    return env
