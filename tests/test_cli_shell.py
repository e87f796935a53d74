"""The command-line shell: help, version, exit codes."""

from __future__ import annotations

import subprocess
import sys

from hgm.cli import COMMANDS, build_parser, main


def test_every_registered_command_has_help():
    """Each registered subcommand builds its parser and documents itself."""
    parser = build_parser()
    text = parser.format_help()
    for name in COMMANDS:
        assert name in text


def test_unknown_command_exits_2(capsys):
    """A misspelt command gives a one-line error and exit code 2."""
    try:
        main(["no-such-command"])
    except SystemExit as exc:
        assert exc.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hgm: error:")


def test_console_script_runs():
    """`python -m hgm --version` works from a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-m", "hgm", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("hgm ")
