"""Where numba keeps fluidbed's compiled functions: one folder per version of the source.

numba's ``cache=True`` checks a compiled function against its own source file only. A kernel that
inlines a function of another module (the pair loop of :mod:`fluidbed.dem.forces` compiles the contact
law of :mod:`fluidbed.dem.contact` into itself) would keep the old law after that module changed, with
no error. Keying the cache folder on a hash of the whole package's source makes every change of any
module a fresh cache, so an upgraded or edited fluidbed never runs stale machine code.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

__all__ = ["source_hash", "numba_cache_dir", "use_numba_cache_dir"]


def source_hash(root: Path) -> str:
    """SHA-256 (16 hex digits) of every ``.py`` file under ``root``, names and contents, in sorted order."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def numba_cache_dir(root: Path) -> Path:
    """``$XDG_CACHE_HOME`` (default ``~/.cache``) / fluidbed / numba / the source hash of ``root``."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "fluidbed" / "numba" / source_hash(root)


def use_numba_cache_dir() -> None:
    """Point numba's cache at :func:`numba_cache_dir` of this package, unless the user set NUMBA_CACHE_DIR.

    The folder goes into the environment, not only into numba's config: numba re-reads its settings
    from the environment whenever the environment changes, which would reset a value set in the config
    alone to numba's default (the stale ``__pycache__``). Processes started from this one inherit it.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir(Path(__file__).parent))
    if "numba.core.config" in sys.modules:
        sys.modules["numba.core.config"].CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
