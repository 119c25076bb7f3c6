import subprocess
import sys

from mfgait.cli import main


def test_help_exits_cleanly(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_is_a_clear_error():
    proc = subprocess.run([sys.executable, "-m", "mfgait.cli", "frobnicate"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "invalid choice" in proc.stderr
    assert "Traceback" not in proc.stderr
