"""numba's cache follows the whole package's source: a change in any module is a fresh cache."""

import os
import subprocess
import sys
from pathlib import Path

import fluidbed
from fluidbed._numba_cache import numba_cache_dir, source_hash


def test_any_changed_module_changes_the_cache_folder(tmp_path):
    (tmp_path / "dem").mkdir()
    law, loop = tmp_path / "dem" / "contact.py", tmp_path / "dem" / "forces.py"
    law.write_text("def f(x):\n    return x\n")
    loop.write_text("from .contact import f\n")
    before = source_hash(tmp_path)
    law.write_text("def f(x):\n    return 2 * x\n")  # the loop's own file is unchanged
    assert source_hash(tmp_path) != before
    law.write_text("def f(x):\n    return x\n")
    assert source_hash(tmp_path) == before


def test_numba_uses_the_folder_of_this_source_unless_the_user_chose_one(tmp_path, monkeypatch):
    from numba.core import config

    ours = str(numba_cache_dir(Path(fluidbed.__file__).parent))
    if os.environ["NUMBA_CACHE_DIR"] == ours:  # not chosen by the user
        assert config.CACHE_DIR == ours
        # numba re-reads its settings when the environment changes: the folder must survive that
        monkeypatch.setenv("FLUIDBED_TEST_CHANGED_ENVIRONMENT", "1")
        config._env_reloader.update()
        assert config.CACHE_DIR == ours
    code = "import fluidbed; from numba.core import config; print(config.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == ours
    env["NUMBA_CACHE_DIR"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(tmp_path)
