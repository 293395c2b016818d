"""Entry point of ``python -m thesis_agents``; see `thesis_agents.cli`."""

import sys

from thesis_agents.cli import main

if __name__ == "__main__":
    sys.exit(main())
