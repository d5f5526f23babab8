"""The ``sb3-meta`` command's entry point, outside the ``sb3_meta`` package so that it runs before the package's
imports (torch, gymnasium, MuJoCo: a few seconds): a Ctrl-C during them ends the command with one line and exit
code 130, not an import traceback."""

from __future__ import annotations

import sys


def main() -> int:
    """Run ``sb3_meta.cli.main``; :return: its exit code (130 if interrupted while the package imports)."""
    try:
        from sb3_meta.cli import main as cli_main
    except KeyboardInterrupt:
        print("sb3-meta: interrupted while starting; nothing was run.", file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
