"""``python held_run.py HOLD READY GO fesed-args...``: the ``fesed`` command, held at one point until the
file GO exists (at most 60 s), after writing the file READY, so that a test can act on a run in progress.

HOLD: ``prepare`` (a DEM run that has chosen its folder, before it writes anything there: a slow set-up)
or ``progress`` (the first progress update of the loop: a run under way)."""
import sys
import time
from pathlib import Path

hold, ready, go, argv = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4:]


def wait():
    ready.write_text("held\n")
    deadline = time.monotonic() + 60.0
    while not go.exists() and time.monotonic() < deadline:
        time.sleep(0.01)


if hold == "prepare":
    from fesed.runs import dem_only as dem_scene

    real_prepare = dem_scene.prepare_out_dir

    def prepare(out_dir, scene):
        wait()
        real_prepare(out_dir, scene)

    dem_scene.prepare_out_dir = prepare
else:
    from fesed.runs import progress

    real_update, calls = progress.Progress.update, []

    def update(self, t):
        calls.append(t)
        if len(calls) == 1:
            wait()
        real_update(self, t)

    progress.Progress.update = update

from fesed.cli import main  # noqa: E402

sys.exit(main(argv))
