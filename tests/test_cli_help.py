"""Every option of the hoid and analysis command lines has a help text, and the words
of the shared option vocabulary mean one thing (docs/architecture.md)."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io

import pytest

COMMANDS = {
    "hoid": [[], ["study"], ["sensitivity"], ["identify"], ["ssid"], ["demo"], ["bench", "nm"],
             ["bench", "ssid"]],
    "analysis": [[], ["run"], ["subject"], ["batch"], ["demo"], ["import"], ["bench"]],
}


def _options(monkeypatch, package: str, argv: list[str]) -> list[argparse.Action]:
    """The actions every parser built by ``package``'s ``main(argv + ['--help'])`` adds."""
    seen: list[argparse.Action] = []
    orig = argparse.ArgumentParser.add_argument

    def add(self, *a, **k):
        act = orig(self, *a, **k)
        seen.append(act)
        return act

    monkeypatch.setattr(argparse.ArgumentParser, "add_argument", add)
    _HELP[(package, tuple(argv))] = _help(package, argv)
    monkeypatch.undo()
    return seen


def _help(package: str, argv: list[str]) -> str:
    """What ``package``'s ``main(argv + ['--help'])`` prints (exit status 0)."""
    main = importlib.import_module(f"{package}.__main__").main
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        try:
            code = main(argv + ["--help"])
        except SystemExit as exc:  # argparse's help action
            code = exc.code
    assert code == 0, (package, argv)
    assert "usage" in out.getvalue().lower(), (package, argv)
    return out.getvalue()


_HELP: dict[tuple[str, tuple[str, ...]], str] = {}


@pytest.mark.parametrize("package", sorted(COMMANDS))
def test_every_option_has_help(monkeypatch, package):
    missing = []
    for argv in COMMANDS[package]:
        for act in _options(monkeypatch, package, argv):
            if isinstance(act, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not act.help:
                missing.append(f"{package} {' '.join(argv)} {'/'.join(act.option_strings) or act.dest}")
    assert not missing, "options without help text: " + "; ".join(missing)


@pytest.mark.parametrize("package", sorted(COMMANDS))
def test_shared_option_words(monkeypatch, package):
    # a count is never a switch, progress is silenced by --quiet, Dask workers are --workers
    for argv in COMMANDS[package]:
        for act in _options(monkeypatch, package, argv):
            opts = set(act.option_strings)
            if "--threads" in opts or "--workers" in opts:
                # an int, or a bounded integer parser (hoid.errors.in_range)
                assert act.type is int or getattr(act.type, "integer", False), (package, argv, opts)
            assert not opts & {"--no-progress", "--dask-workers", "--output"}, (package, argv, opts)
            if "--quiet" in opts:
                assert isinstance(act, argparse._StoreTrueAction)


@pytest.mark.parametrize("package", sorted(COMMANDS))
def test_every_command_help_ends_with_examples_and_exit_statuses(monkeypatch, package):
    for argv in COMMANDS[package]:
        if not argv:
            continue  # the top-level overview lists the commands
        _options(monkeypatch, package, argv)
        text = _HELP[(package, tuple(argv))]
        assert "examples:" in text and f"python -m {package} {argv[0]}" in text, (package, argv)
        assert "exit status: 0 ok" in text and "4 stopped, resumable" in text, (package, argv)


@pytest.mark.parametrize("package", sorted(COMMANDS))
def test_every_dask_command_takes_a_scheduler_with_its_security_file(monkeypatch, package):
    # a command that starts a Dask cluster (--workers) also runs on the lab's scheduler,
    # and a scheduler of several machines is reached over TLS only (docs/analysis.md)
    for argv in COMMANDS[package]:
        opts = {o for act in _options(monkeypatch, package, argv) for o in act.option_strings}
        if "--workers" in opts or "--scheduler" in opts:
            assert {"--scheduler", "--security"} <= opts, (package, argv)


def test_every_epilog_lists_the_exit_statuses_the_code_returns():
    """The epilog of each command line is made from hoid.exitcodes, lists every status,
    and names the lock refusal (a subject folder in use) under the status it returns."""
    import re
    from pathlib import Path

    from experiment.runfile.lock import SubjectBusyError
    from hoid.errors import exit_status
    from hoid.exitcodes import EPILOG, MEANINGS, ExitCode

    assert set(MEANINGS) == set(ExitCode)
    listed = [int(n) for n in re.findall(r"(?:^exit status: |, )(\d+) ", EPILOG)]
    assert listed == [int(c) for c in ExitCode], listed
    busy = exit_status(SubjectBusyError("d/S01: in use by pid 1 on host h", {}))
    assert busy == ExitCode.IO and "subject folder in use by another session" in MEANINGS[busy]
    root = Path(__file__).resolve().parents[1]
    for package, argv in (("experiment", ["session"]), ("experiment", ["recover"]),
                          ("experiment", []), ("analysis", ["batch"]), ("hoid", ["ssid"])):
        text = _help(package, argv)
        assert EPILOG in text, (package, argv, text[-600:])
    docs = " ".join((root / "docs" / "experiment.md").read_text().split())
    assert "6 output not writable" in docs and "the subject folder in use by another session" \
        in docs[docs.index("6 output not writable"):][:400]
