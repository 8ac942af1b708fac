"""Command line of hoid: ``python -m hoid <command> ...``.

Each command lives in its own module exposing ``main(argv: list[str]) -> int``; this
dispatcher only maps names to modules, so families can be added without touching the
others.
"""

from __future__ import annotations

import importlib
import sys

from hoid import __version__
from hoid.errors import cli_main
from hoid.exitcodes import EPILOG, ExitCode

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("hoid.cli.demo", "virtual-operator summary of a protocol (var e, var u, noise ratio per condition)"),
    "simulate": ("hoid.cli.demo", "alias of demo"),
    "identify": ("hoid.nm.cli", "identify operator parameters from a frequency-data file"),
    "sensitivity": ("hoid.nm.sensitivity_cli", "cost-function sensitivity analysis (App. 5)"),
    "ssid": ("hoid.ssid.cli", "subsystem identification on a frequency-data file"),
    "study": ("hoid.studies.cli", "Monte-Carlo studies reproducing the thesis"),
}
BENCHES: dict[str, str] = {"nm": "hoid.nm.bench", "ssid": "hoid.ssid.bench"}


def _usage() -> str:
    lines = ["usage: python -m hoid <command> [options]   (also: manctl-hoid)", "",
             "commands:"]
    for name, (_, text) in COMMANDS.items():
        lines.append(f"  {name:12s} {text}")
    lines.append(f"  {'bench':12s} benchmarks: {', '.join(BENCHES)} (python -m hoid bench NAME --help)")
    lines += ["", "options:", "  -h, --help    this text; COMMAND --help for a command's options",
              "  --version     print the version and exit", "",
              "example: python -m hoid demo --protocol bentinck2020", "", EPILOG]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return ExitCode.OK if argv else ExitCode.USAGE
    if argv[0] == "--version":
        print(f"manctl {__version__}")
        return ExitCode.OK
    cmd, rest = argv[0], argv[1:]
    if cmd == "bench":
        if rest and rest[0] in ("-h", "--help"):
            print(f"usage: python -m hoid bench {{{','.join(BENCHES)}}} [options]\n\n"
                  f"benchmarks: {', '.join(BENCHES)}; python -m hoid bench NAME --help for "
                  f"each one's options (see docs/benchmarks.md)")
            return ExitCode.OK
        if not rest or rest[0] not in BENCHES:
            print(f"hoid bench: choose one of {', '.join(BENCHES)}", file=sys.stderr)
            return ExitCode.USAGE
        modname, rest = BENCHES[rest[0]], rest[1:]
    elif cmd in COMMANDS:
        modname = COMMANDS[cmd][0]
    else:
        print(f"hoid: unknown command {cmd!r}\n\n{_usage()}", file=sys.stderr)
        return ExitCode.USAGE
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        if exc.name and modname.startswith(exc.name):
            print(f"hoid: command {cmd!r} is not available in this build", file=sys.stderr)
            return ExitCode.INTERNAL
        raise
    # each command reports its own errors through cli_main; this catches what escapes
    # before it (an interrupt while the command's modules load)
    return cli_main("hoid", lambda: mod.main(rest))


if __name__ == "__main__":
    sys.exit(main())
