"""The `mavtraj` entry point: argument pre-processing, a closed pipe, the last-resort handler."""

from __future__ import annotations

import os
import subprocess
import sys

from mavtraj import cli


def test_negative_numbers_are_joined_to_their_flag():
    assert cli._join_negative_values(["plan", "--from", "-1.5,0,1"]) == ["plan", "--from=-1.5,0,1"]


def test_double_dash_ends_the_options():
    argv = ["goto", "--json", "--", "-5,0,-3"]
    assert cli._join_negative_values(argv) == argv


def test_closed_pipe_is_quiet():
    """`mavtraj plan --json | head`: the reader is gone before the writer writes. No
    BrokenPipeError traceback, exit 141 (128 + SIGPIPE)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    code = "import sys; from mavtraj.cli import main; sys.exit(main())"
    args = ["plan", "--mass", "1.4", "--from", "0,0,0", "--to", "10,0,-5", "--json"]
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code, *args],
            stdout=write_end, stderr=subprocess.PIPE, timeout=120, check=False,
        )  # fmt: skip
    finally:
        os.close(write_end)
    assert b"Traceback" not in proc.stderr, proc.stderr.decode()
    assert proc.returncode == cli.EXIT_BROKEN_PIPE


def test_a_bug_is_one_line_not_a_traceback(monkeypatch, capsys):
    def boom(_args):
        raise RuntimeError("unexpected state 42")

    parser = cli.build_parser()
    real_parse = parser.parse_args

    def parse(argv):
        ns = real_parse(argv)
        ns.func = boom
        return ns

    monkeypatch.setattr(parser, "parse_args", parse)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    rc = cli.main(["plan", "--mass", "1.4", "--from", "0,0,0", "--to", "1,0,-2"])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_INTERNAL_ERROR
    assert "Traceback" not in err
    assert err.strip().count("\n") == 0
    assert "RuntimeError: unexpected state 42" in err
