"""`loadersim replay FILE.rrd`: opens a saved recording in the Rerun viewer."""

from __future__ import annotations

import subprocess
from pathlib import Path

import rerun as rr

from loadersim.exceptions import LoaderSimError
from loadersim.recording import has_display, viewer_command


def check_recording(path: str | Path) -> Path:
    """Raises LoaderSimError unless `path` is a readable Rerun recording."""
    path = Path(path)
    if not path.is_file():
        raise LoaderSimError(f"recording not found: {path}")
    from rerun.chunk import RrdReader

    try:
        RrdReader(str(path)).store().summary()
    except Exception as exc:  # the reader raises its own types for corrupt or foreign files
        raise LoaderSimError(f"{path} is not a readable Rerun {rr.__version__} recording: {exc}") from exc
    return path


def replay(path: str | Path) -> int:
    """Opens the viewer on `path`; without a display, says how to open it elsewhere."""
    path = check_recording(path)
    if not has_display():
        print(f"no display here: copy {path} to a machine with a display and run\n"
              f"    pip install rerun-sdk=={rr.__version__} && rerun {path.name}\n"
              f"(recordings load only in the same or the next Rerun version)")
        return 0
    subprocess.Popen([*viewer_command(), str(path)], start_new_session=True)
    return 0
