"""Subcommands of ``openmocap-studio`` (one module each, see cli.py).

Each module has ``add_parser(subparsers) -> argparse.ArgumentParser`` that sets
``func=run`` on its parser; ``run(args) -> int`` returns the exit code. Progress
goes to stderr, results to stdout; InputError → exit 2 (handled in cli.main).

cli.py imports every one of these modules to build the parser, so at module level
they import only the standard library and light modules (errors, progress): numpy,
OpenCV, SciPy, numba, Qt and the pipeline are imported inside the functions that
use them (``--help`` and ``--version`` then answer at once;
tests/commands/test_cli_light.py checks it).
"""
