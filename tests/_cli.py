"""The tests' way to run the command line in-process: (exit code, stdout, stderr)."""

from __future__ import annotations

from divroute import cli


def run(args, capsys):
    code = cli.main(args)
    out = capsys.readouterr()
    return code, out.out, out.err
