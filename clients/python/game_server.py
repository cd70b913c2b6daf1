"""Runs swp_client.game_server (install the client first: pip install ./clients/python)."""

import sys

from swp_client.game_server import main

if __name__ == "__main__":
    sys.exit(main())
