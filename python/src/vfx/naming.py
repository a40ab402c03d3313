"""Where a run's iceoryx2 files live, and where the process binaries are.

The rules are the executive's (`RunId` in runtime/src/ipc.rs; `naming` in contract.json):
every run has its own iceoryx2 prefix `vfx<euid>_<run id>_` and root path `<base>/<run id>/`.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import time
from pathlib import Path
from typing import Optional

import iceoryx2 as iox2

_RUN_ID = re.compile(r"[a-z0-9_]{1,24}")


def check_run_id(run_id: str) -> str:
    """The run id, or ValueError naming it: 1 to 24 characters of a-z, 0-9 and _."""
    if not isinstance(run_id, str) or not _RUN_ID.fullmatch(run_id):
        raise ValueError(f"run id `{run_id}` must be 1 to 24 characters of a-z, 0-9 and _")
    return run_id


def fresh_run_id() -> str:
    """A run id of this process and the clock (as the executive makes them)."""
    return f"py{os.getpid()}_{time.monotonic_ns() & 0xFFFFFF:x}"


def base_dir() -> str:
    """$XDG_RUNTIME_DIR/vfx when XDG_RUNTIME_DIR is absolute, a real directory of the
    effective user that group and others may not write, and the result is at most 24 bytes;
    otherwise /tmp/vfx_<euid>."""
    xdg = os.environ.get("XDG_RUNTIME_DIR", "")
    base = os.path.join(xdg, "vfx")
    if xdg.startswith("/") and len(base.encode()) <= 24:
        try:
            st = os.lstat(xdg)
        except OSError:
            st = None
        if st is not None and stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid() and st.st_mode & 0o022 == 0:
            return base
    return f"/tmp/vfx_{os.geteuid()}"


def prefix(run_id: str) -> str:
    return f"vfx{os.geteuid()}_{check_run_id(run_id)}_"


def root_path(run_id: str) -> str:
    return f"{base_dir()}/{check_run_id(run_id)}/"


def config(run_id: str) -> "iox2.config.Config":
    """iceoryx2's configuration for the run: its prefix and root path."""
    c = iox2.config.default()
    c.global_cfg.prefix = iox2.FileName.new(prefix(run_id))
    c.global_cfg.root_path = iox2.Path.new(root_path(run_id))
    return c


def find_binary(name: str, bin_dir: Optional[os.PathLike] = None) -> Path:
    """The `plant`, `observer`, `controller` or `executive` binary: in `bin_dir` if given,
    else in $VFX_BIN_DIR if set, else on PATH. FileNotFoundError names where it looked."""
    where = bin_dir if bin_dir is not None else os.environ.get("VFX_BIN_DIR")
    if where is not None:
        p = Path(where) / name
        if p.is_file() and os.access(p, os.X_OK):
            return p
        raise FileNotFoundError(f"no executable `{name}` in {where} (build with `cargo build --release`)")
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f"`{name}` is not on PATH: give bin_dir= or set VFX_BIN_DIR to the folder of the built binaries (target/release)"
        )
    return Path(found)
