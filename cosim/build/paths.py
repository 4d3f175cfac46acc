"""Where the project writes: built FMUs, runs, studies and campaigns.

One root, :func:`home`, chosen in this order:

1. the environment variable ``AUV_COSIM_HOME`` (the CLI's ``--home DIR`` sets it);
2. ``<checkout>/artifacts`` when the package runs from a source checkout
   (``pyproject.toml`` and ``fmu_sources/`` beside the ``cosim`` package) whose
   ``artifacts/`` is writable, so that the README's commands write there;
3. ``$XDG_DATA_HOME/auv-ppc-cosim`` (default ``~/.local/share/auv-ppc-cosim``),
   for an installed wheel; a relative ``XDG_DATA_HOME`` is ignored, and an
   empty or relative ``HOME`` is refused (never the filesystem root).

Below it: ``fmus/`` (or ``$COSIM_FMU_DIR``), ``runs/<scenario>/``,
``verification/``, ``campaigns/<name>/``, ``comparisons/<scenario>/``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_HOME", "ENV_FMU_DIR", "home", "fmu_dir", "checkout_root"]

#: Environment variable overriding the root of everything the project writes.
ENV_HOME = "AUV_COSIM_HOME"
#: Environment variable overriding where the FMUs are built and looked up.
ENV_FMU_DIR = "COSIM_FMU_DIR"

_PKG = Path(__file__).resolve().parent.parent   # the cosim package


def checkout_root() -> Path | None:
    """The source checkout holding this package, or None for an installed package."""
    root = _PKG.parent
    if (root / "pyproject.toml").is_file() and (root / "fmu_sources").is_dir():
        return root
    return None


def home() -> Path:
    """The root directory of built FMUs, runs, studies and campaigns (see the module docstring)."""
    env = os.environ.get(ENV_HOME)
    if env:
        return Path(env).expanduser()
    root = checkout_root()
    if root is not None and os.access(root / "artifacts" if (root / "artifacts").exists() else root, os.W_OK):
        return root / "artifacts"
    data = os.environ.get("XDG_DATA_HOME") or ""
    if not os.path.isabs(data):  # the XDG spec: a relative value is to be ignored
        user = os.environ.get("HOME", "")
        if not os.path.isabs(user) or user.rstrip("/") == "":
            from ..engine.io import OutputDirError

            raise OutputDirError(f"HOME is {user!r}, which names no home directory (and XDG_DATA_HOME is unset): "
                                 f"nothing is written under the filesystem root; set HOME, XDG_DATA_HOME or "
                                 f"AUV_COSIM_HOME (or --home DIR)")
        data = os.path.join(user, ".local", "share")
    return Path(data) / "auv-ppc-cosim"


def fmu_dir() -> Path:
    """Where the project's FMUs are built and where bare model names resolve."""
    env = os.environ.get(ENV_FMU_DIR)
    return Path(env).expanduser() if env else home() / "fmus"
