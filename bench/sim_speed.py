"""Real-time factor of the full bimanual insertion loop (same code as ``bimanual sim bench``).

Physics + both admittance controllers + IK + 100 Hz recording, headless, one core; the headline
figure counts the ticks with the bracket touching the pegs/fixture. Usage::

    python bench/sim_speed.py [--json] [--scene bimanual|single] [--repeat N] [--duration S]
"""

from __future__ import annotations

import sys

from server.cli import main

if __name__ == "__main__":
    sys.exit(main(["sim", "bench", *sys.argv[1:]]))
