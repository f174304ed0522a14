"""`motskit` entry point. Subcommands are the modules of motskit.cli that define
`register(subparsers)`; each registers its parser and sets `func(args) -> int`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import motskit
import motskit.cli as cli_pkg
from motskit.data.errors import MOTSFormatError


def _command_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(cli_pkg.__path__)
                  if m.name != "main" and not m.name.startswith("_"))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """All subcommands, or only the module `only` (so `motskit eval` does not import torch)."""
    parser = argparse.ArgumentParser(
        prog="motskit", description="Multi-object tracking and segmentation (KITTI MOTS)."
    )
    parser.add_argument("--version", action="version", version=f"motskit {motskit.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in [only] if only else _command_modules():
        mod = importlib.import_module(f"motskit.cli.{name}")
        if hasattr(mod, "register"):
            mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    first = argv[0].replace("-", "_") if argv and not argv[0].startswith("-") else None
    parser = build_parser(first if first in _command_modules() else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (MOTSFormatError, FileNotFoundError, ValueError) as e:
        print(f"motskit {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
