"""Subcommands of ``openmocap-studio`` (one module each, see cli.py).

Each module has ``add_parser(subparsers) -> argparse.ArgumentParser`` that sets
``func=run`` on its parser; ``run(args) -> int`` returns the exit code. Progress
goes to stderr, results to stdout; InputError → exit 2 (handled in cli.main).
"""
