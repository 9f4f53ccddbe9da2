"""The `saos` command line on a machine without the simulator: ``python tests/without_sitl.py run ...``.

The simulator package ``sitl`` and Dask (what the simulator's batch jobs run on: ``dask``,
``distributed``) are made unimportable (an import of them raises ImportError) before the command line
starts, so a flight-path command (``run``, ``preflight``, ``log``) that reached for them fails instead of
passing because the checkout or the venv happens to hold them.
"""

from __future__ import annotations

import sys


BLOCKED = ("sitl", "dask", "distributed")


class _NoSimulator:
    def find_spec(self, name, path=None, target=None):
        root = name.split(".", 1)[0]
        if root in BLOCKED:
            what = "the simulator package" if root == "sitl" else "Dask"
            raise ImportError(f"{name}: {what} is not installed on this machine")
        return None


sys.meta_path.insert(0, _NoSimulator())

from saos_companion.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
