"""The compose demo: the file validates with a tool that needs no engine, and every service of ours runs a
console command that exists and starts (`--help`) with the arguments it is given."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import offboard.cli.offboard
import offboard.cli.target
import sitl.cli

ROOT = Path(__file__).resolve().parents[1]
PARSERS = {
    "dock-sitl": sitl.cli.build_parser,
    "dock-target": offboard.cli.target.build_parser,
    "dock-offboard": offboard.cli.offboard.build_parser,
}
COMPOSE = ROOT / "docker" / "compose.yaml"
OUR_COMMANDS = {"dock-sitl", "dock-target", "dock-offboard"}


def _services() -> dict:
    return yaml.safe_load(COMPOSE.read_text())["services"]


def test_compose_file_validates_without_an_engine():
    tool = shutil.which("docker-compose")
    if tool is None:
        if os.environ.get("CI"):
            pytest.fail("docker-compose (Debian package) is required in CI to validate docker/compose.yaml")
        pytest.skip("docker-compose not installed (CI installs it)")
    out = subprocess.run([tool, "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr


def test_compose_has_the_router_and_the_three_processes():
    services = _services()
    assert {"zenohd", "sitl", "target", "offboard"} <= set(services)
    assert "--cfg" in services["zenohd"]["command"] and "scouting/multicast/enabled:false" in services["zenohd"]["command"]
    for name in ("target", "offboard"):
        cmd = services[name]["command"]
        assert "--zenoh-mode=client" in cmd and "--zenoh-connect=tcp/zenohd:7447" in cmd
        assert "healthcheck" in services[name]


@pytest.mark.parametrize("service", ["sitl", "target", "offboard"])
def test_service_command_exists_and_accepts_its_arguments(service):
    command = _services()[service]["command"]
    assert command[0] in OUR_COMMANDS
    exe = Path(sys.executable).with_name(command[0])
    assert exe.exists(), f"{command[0]} is not installed as a console script"
    # The command's own parser must accept every argument the service passes (an unknown flag exits 2) ...
    PARSERS[command[0]]().parse_args(command[1:])
    # ... and the installed command starts.
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout
