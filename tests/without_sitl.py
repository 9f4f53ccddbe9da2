"""The `saos` command line on a machine without the simulator: ``python tests/without_sitl.py run ...``.

The simulator package ``sitl`` is made unimportable (an import of it raises ImportError) before the
command line starts, so a flight-path command (``run``, ``preflight``, ``log``) that reached for it fails
instead of passing because the checkout happens to hold it.
"""

from __future__ import annotations

import sys


class _NoSimulator:
    def find_spec(self, name, path=None, target=None):
        if name == "sitl" or name.startswith("sitl."):
            raise ImportError(f"{name}: the simulator package is not installed on this machine")
        return None


sys.meta_path.insert(0, _NoSimulator())

from saos_companion.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
