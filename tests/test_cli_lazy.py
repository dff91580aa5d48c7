"""``crane-pin`` starts lazily: the static top-level help matches the commands, a command imports
only its own module, and no traceback reaches a user."""

import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import click
import typer.core
import typer.main

from crane_pin.cli import _static_help, app, main
from crane_pin.cli.app import COMMANDS, SUMMARY_WIDTH


def test_static_help_lists_every_command_with_its_summary():
    group = typer.main.get_command(app)
    ctx = click.Context(group)
    assert sorted(group.list_commands(ctx)) == sorted(COMMANDS)
    for name, (module, summary) in COMMANDS.items():
        command = group.get_command(ctx, name)
        assert command.get_short_help_str(limit=SUMMARY_WIDTH) == summary, name
        if command.callback is not None:  # a group (study) has none
            assert command.callback.__module__ == f"crane_pin.cli.{module}", name
    assert all(name in _static_help() for name in COMMANDS)


def test_help_and_version_import_no_command_and_a_command_only_its_module():
    help_version = ("import sys; from crane_pin.cli import main\n"
                    "for args in (['--help'], ['--version']):\n"
                    "    main(args)\n"
                    "print(sorted(m for m in sys.modules if m.startswith('crane_pin.cli.')))\n"
                    "print('pinocchio' in sys.modules)")
    command = ("import sys; from crane_pin.cli import main\n"
               "try:\n    main(['cranes'])\nexcept SystemExit:\n    pass\n"
               "print(sorted(m for m in sys.modules if m.startswith('crane_pin.cli.')))")

    def lines(code: str) -> list[str]:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True).stdout.splitlines()

    # two fresh interpreters, independent: side by side (each waits on its own imports)
    with ThreadPoolExecutor(2) as pool:
        out, out_command = pool.map(lines, (help_version, command))
    assert "crane-pin 0.1.0" in out and out[-1] == "False"
    assert out[-2] == "['crane_pin.cli.app']"
    assert out_command[-1] == "['crane_pin.cli.app', 'crane_pin.cli.catalog']"


def test_an_unexpected_error_is_one_line_not_a_traceback(monkeypatch, capsys):
    import crane_pin.cli.catalog as catalog

    def broken(*a, **k):
        raise TypeError("boom")

    monkeypatch.setattr(catalog, "shipped_crane_names", broken)
    monkeypatch.delenv("CRANE_PIN_TRACEBACK", raising=False)
    try:
        main(["cranes"])
    except SystemExit as exc:
        assert exc.code == 1
    err = capsys.readouterr().err
    assert err.startswith("crane-pin: internal error: TypeError: boom") and "Traceback" not in err


def test_help_names_what_a_value_is():
    from typer.testing import CliRunner

    text = CliRunner().invoke(app, ["simulate", "--help"]).output
    assert "--q0 JOINT=VALUE" in text and "--wind SPEC" in text and "--role ROLE=NAME" in text
    assert "<list[str]>" not in text and "--wind <str>" not in text


def test_a_command_parses_its_values_without_pydantic():
    """typer would import pydantic (~0.2 s CPU) to convert str/float/int/Path values; the app's
    own converter gives the same values and refuses bad ones with exit 2."""
    code = ("import sys; from crane_pin.cli import main\n"
            "try:\n    main(['cranes', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('pydantic' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[-1] == "False"
    from pathlib import Path

    from typer.testing import CliRunner

    from crane_pin.cli.app import _Command

    seen = {}
    probe_app = typer.Typer()

    @probe_app.command(cls=_Command)
    def probe(x: float = typer.Option(0.5, "--x"), n: int = typer.Option(None, "--n", min=1),
              p: list[str] = typer.Option(None, "--p"),
              path: Path = typer.Option(None, "--path"),
              flag: bool = typer.Option(False, "--flag")) -> None:
        seen.update(x=x, n=n, p=p, path=path, flag=flag)

    runner = CliRunner()
    ok = runner.invoke(probe_app, ["--x", " 1e-3", "--n", "3", "--p", "a=1", "--p", "b",
                                   "--path", "out/r.csv", "--flag"])
    assert ok.exit_code == 0, ok.output
    assert seen == {"x": 1e-3, "n": 3, "p": ["a=1", "b"], "path": Path("out/r.csv"),
                    "flag": True}
    assert type(seen["x"]) is float and type(seen["n"]) is int
    for args, message in ((["--x", "abc"], "Input should be a valid number, got 'abc'"),
                          (["--n", "1.5"], "Input should be a valid integer, got '1.5'"),
                          (["--n", "0"], "greater than or equal to 1")):
        bad = runner.invoke(probe_app, args)
        assert bad.exit_code == 2 and message in bad.output, bad.output


def _commands(group, ctx, prefix=()):
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)
        if isinstance(command, typer.core.TyperGroup):
            yield from _commands(command, click.Context(command, parent=ctx), (*prefix, name))
        else:
            yield " ".join((*prefix, name)), command


def test_every_output_folder_is_dash_o_output():
    group = typer.main.get_command(app)
    folders = {}
    for name, command in _commands(group, click.Context(group)):
        for param in command.params:
            if (isinstance(param, typer.core.TyperOption)
                    and "directory" in (param.help or "").lower()):
                folders[name] = param
                assert {"-o", "--output"} <= set(param.opts), (name, param.opts)
                assert param.metavar == "DIR", (name, param.metavar)
    # the commands that write a folder: demo, plot, analyze's plots, studies, envelope
    assert {"demo", "plot", "analyze", "study ropes", "study forecast", "study models",
            "envelope"} <= set(folders), sorted(folders)


def test_arguments_show_their_name_not_a_python_type():
    from typer.testing import CliRunner

    runner = CliRunner()
    group = typer.main.get_command(app)
    for name, _ in _commands(group, click.Context(group)):
        text = runner.invoke(app, [*name.split(), "--help"]).output
        assert not re.search(r"<(str|int|float|path|Path|list\[\w+\])>", text), (name, text)
