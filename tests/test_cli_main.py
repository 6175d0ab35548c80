"""The command table: one module per command, plugin commands, unknown commands and the PROJECT shorthand."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from geoloc_studio.cli.main import COMMANDS, main
from geoloc_studio.errors import GeolocError, UsageError


def test_each_command_lives_in_the_module_named_after_it_and_registers_only_itself():
    for name, module in COMMANDS.items():
        assert module.__name__ == f"geoloc_studio.cli.{name.replace('-', '_')}"
        subparsers = argparse.ArgumentParser().add_subparsers()
        module.register(subparsers)
        assert list(subparsers.choices) == [name]
        assert subparsers.choices[name].get_default("func") is not None


def test_help_lists_every_command_and_the_plugin_one(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert f"    {name}" in out
    with pytest.raises(SystemExit):
        main(["drive", "--help"])
    assert "generate-sample" in capsys.readouterr().out  # from the geoloc-samples plugin's entry point


def test_misspelt_command_gets_did_you_mean(capsys):
    assert main(["relocalize", "proj", "--segment", "seg-001"]) == 2
    err = capsys.readouterr().err
    assert "'relocalize' is neither a command nor an existing project folder; did you mean 'relocalise'?" in err
    assert "usage: geoloc-studio open" not in err


def test_unknown_word_without_a_close_command_lists_the_commands(capsys):
    assert main(["zzz"]) == 2
    assert "commands: new, check," in capsys.readouterr().err


def test_an_existing_path_opens_as_a_project(tmp_path, capsys):
    (tmp_path / "project.toml").write_text("not toml [")
    # `geoloc-studio PROJECT` is `open PROJECT`: the project file is read (and its error shown) before any screen.
    assert main([str(tmp_path)]) == 1
    assert "project.toml" in capsys.readouterr().err


def test_usage_error_is_a_geoloc_error_with_exit_code_2(tmp_path, capsys):
    assert issubclass(UsageError, GeolocError)
    assert main(["open", str(tmp_path / "missing")]) == 2
    assert "no such project folder or file" in capsys.readouterr().err


def test_command_modules_do_not_import_their_domain_code():
    code = ("import sys; import geoloc_studio.cli.main as m; m.build_parser(); "
            "print(' '.join(sorted(n for n in sys.modules if n.startswith('geoloc_studio.'))))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert not [n for n in loaded if n.split(".")[1] in ("mapping", "forecast", "drives", "app", "terrain")], loaded


def test_a_broken_plugin_command_is_named_and_left_out(tmp_path):
    # A real (if tiny) installed distribution whose command entry point cannot be imported.
    info = tmp_path / "broken_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[geoloc_studio.commands]\nboom = no_such_module_for_geoloc\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run([sys.executable, "-m", "geoloc_studio.cli.main", "--help"], capture_output=True, text=True,
                         env=env, check=False)
    assert out.returncode == 0
    assert "plugin command 'boom' (no_such_module_for_geoloc) cannot be loaded: ModuleNotFoundError" in out.stderr
    assert "relocalise" in out.stdout


def test_open_imports_only_its_own_command_module():
    # `geoloc-studio open` starts the app: the other commands and the plugins' metadata
    # (importlib.metadata) cost it ~0.07 s before its first frame.
    code = ("import sys, geoloc_studio.cli.open as o; o.run = lambda args: 0; "
            "from geoloc_studio.cli.main import main; assert main(['open', sys.argv[1]]) == 0; "
            "print(' '.join(sorted(n for n in sys.modules if n.startswith('geoloc_studio.cli.') "
            "or n == 'importlib.metadata')))")
    out = subprocess.run([sys.executable, "-c", code, "."], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["geoloc_studio.cli.main", "geoloc_studio.cli.open"]
