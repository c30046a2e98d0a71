"""``python -m lidar_nav_envs.cli``: the command line as a module (the fast-CPU restart runs
the command again this way)."""

import sys

from lidar_nav_envs.cli import main

if __name__ == "__main__":
    sys.exit(main())
