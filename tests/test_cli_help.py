"""The command line's own help: --version, every option's default shown in every --help, and
--help answered without importing the heavy libraries."""

import argparse
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import tiltcopter
from tiltcopter import cli

ROOT = Path(__file__).resolve().parents[1]


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub


def _rendered(parser, action) -> str:
    """The --help entry of one option, on one line (wide: no line breaks inside a value)."""
    f = parser.formatter_class(prog=parser.prog, width=10_000)
    f.add_argument(action)
    return " ".join(f.format_help().split())


def _parse_shown(action, text: str):
    """The value a shown default stands for, read back as the option reads its values."""
    if isinstance(action, argparse.BooleanOptionalAction):
        return {"on": True, "off": False}[text]
    conv = action.type or str
    if action.nargs in ("+", "*") or isinstance(action.nargs, int):
        return [conv(t) for t in text.split()]
    return conv(text)


def test_every_option_with_a_default_shows_it_in_every_help():
    parser = cli._parser()
    subs = dict(_subparsers(parser))
    assert set(subs) >= {"run", "sweep", "schema", "trim", "envelope", "efficiency", "passage", "tunnel", "window"}
    checked = 0
    for name, sub in subs.items():
        assert sub.description, f"tiltcopter {name} --help says nothing about what it does"
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            entry = _rendered(sub, action)
            assert action.help and len(action.help) > 8, f"{name} {action.option_strings}: no help text"
            flag = action.nargs == 0 and not isinstance(action, argparse.BooleanOptionalAction)
            if flag or action.default is None:
                assert "(default:" not in entry, entry
                continue
            assert entry.count("(default: ") == 1, entry
            shown = entry.split("(default: ", 1)[1].rsplit(")", 1)[0]
            assert _parse_shown(action, shown) == action.default, (name, action.dest, shown)
            checked += 1
        assert "(default: " in " ".join(sub.format_help().split()) or name in ("schema", "warm", "presets")
    assert checked >= 50


def test_version_is_the_package_version(capsys):
    assert cli.main(["--version"]) == 0
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert capsys.readouterr().out.strip() == f"tiltcopter {version}" == f"tiltcopter {tiltcopter.__version__}"


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["run", "--help"], ["sweep", "--help"]])
def test_help_imports_nothing_heavy(argv):
    code = ("import sys; from tiltcopter.cli import main; code = main(%r); "
            "heavy = sorted(m for m in ('numpy', 'scipy', 'numba', 'matplotlib', 'pydantic', 'pyarrow') "
            "if m in sys.modules); print(code, heavy)" % (argv,))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"}).stdout
    assert out.strip().splitlines()[-1] == "0 []"
