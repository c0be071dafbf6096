"""The ``flap`` command: one entry point whose subcommands come from every flap package.

Each package registers its subcommands under the ``flap.commands`` entry-point group (see the
packages' ``setup.py``); an entry point names a ``register(subparsers)`` function that adds one
subparser and sets ``func`` (called with the parsed namespace, returning an exit code). Modules are
imported only when ``flap`` starts, so a package whose optional pieces are missing still lists.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='flap',
        description='Flapping-wing gait exploration: simulate, optimize, analyse, fly.')
    parser.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for ep in sorted(entry_points(group='flap.commands'), key=lambda e: e.name):
        try:
            register = ep.load()
        except (ImportError, AttributeError) as err:  # one broken package must not hide the rest
            print(f'flap: subcommand {ep.name!r} unavailable: {err}', file=sys.stderr)
            continue
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``flap`` with ``argv`` (default: ``sys.argv[1:]``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format='%(asctime)s %(levelname)s %(name)s: %(message)s', datefmt='%H:%M:%S')
    if not getattr(args, 'func', None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except ValueError as err:  # bad input: one clear line, no traceback
        print(f'flap {args.command}: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
