"""Where the SMARTS env keeps its state: a metricwrap cache directory, never ``~/.smarts``.

The directory is ``$METRICWRAP_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/metricwrap``, else
``~/.cache/metricwrap``; without a usable home directory, ``<tmp>/metricwrap-<uid>``. Built
scenarios go under ``<cache>/smarts/scenarios/``, and the files SMARTS itself writes to its
"user directory" (SUMO run logs, duarouter's routing files, an optional ``engine.ini``) under
``<cache>/smarts/user/``: SMARTS 2.0.1 hard-codes ``~/.smarts`` in
``smarts.core.utils.file.smarts_local_user_dir``, which :func:`redirect_smarts_user_dir`
replaces, so nothing depends on ``$HOME``.

Example:
    >>> import os
    >>> os.environ["METRICWRAP_CACHE_DIR"] = "/tmp/mw-cache-example"
    >>> str(cache_dir())
    '/tmp/mw-cache-example'
    >>> del os.environ["METRICWRAP_CACHE_DIR"]
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

ENV_VAR = "METRICWRAP_CACHE_DIR"


def cache_dir() -> Path:
    """The metricwrap cache directory (not created)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "metricwrap"
    try:
        home = Path.home()
    except (KeyError, RuntimeError):  # no $HOME and no passwd entry
        home = None
    if home is None or not os.access(home, os.W_OK):
        return Path(tempfile.gettempdir()) / f"metricwrap-{os.getuid()}"
    return home / ".cache" / "metricwrap"


def smarts_dir() -> Path:
    """``<cache>/smarts``: built scenarios and SMARTS's own files."""
    return cache_dir() / "smarts"


def redirect_smarts_user_dir() -> Path:
    """Point SMARTS's user directory (``~/.smarts`` upstream) at ``<cache>/smarts/user``.

    Every SMARTS caller reaches the directory through this one module-level function (directly
    or through ``make_dir_in_smarts_log_dir``, which looks it up at call time), so replacing it
    once per process is enough; the SMARTS extra must be installed.
    """
    from smarts.core.utils import file as smarts_file

    user = smarts_dir() / "user"

    def smarts_local_user_dir() -> str:
        user.mkdir(parents=True, exist_ok=True)
        return str(user)

    smarts_file.smarts_local_user_dir = smarts_local_user_dir
    return user
