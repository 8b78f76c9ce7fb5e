"""Shared fixtures: the `girl` command built by cargo, run on the same input as the bindings."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]


def _build_girl_binary() -> Path:
    """Builds the `girl` command with cargo and returns the executable's path (from cargo's
    own artifact messages, so any CARGO_TARGET_DIR works)."""
    out = subprocess.run(
        ["cargo", "build", "--quiet", "-p", "girl-cli", "--bin", "girl", "--message-format=json"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") and msg["target"]["name"] == "girl":
            return Path(msg["executable"])
    raise RuntimeError("cargo built no `girl` executable")


@pytest.fixture(scope="session")
def girl_bin() -> Path:
    """The `girl` executable: $GIRL_BIN (set by .ci/run), else built here with cargo."""
    env = os.environ.get("GIRL_BIN")
    path = Path(env) if env else _build_girl_binary()
    assert path.is_file(), f"no girl executable at {path}"
    return path


class Cli:
    """Runs the `girl` command."""

    def __init__(self, binary: Path) -> None:
        self.binary = binary

    def run(self, *args: Any) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(self.binary), *map(str, args)], capture_output=True, text=True
        )

    def json(self, *args: Any) -> Any:
        """Runs with `--json` and parses stdout; fails the test on a non-zero exit."""
        p = self.run(*args, "--json")
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)

    def error(self, *args: Any) -> str:
        """Runs a command that must fail cleanly; returns the message after `error: `."""
        p = self.run(*args)
        assert p.returncode == 1, (p.returncode, p.stdout, p.stderr)
        assert "panicked" not in p.stderr, p.stderr
        lines = p.stderr.strip().splitlines()
        assert lines and lines[-1].startswith("error: "), p.stderr
        return lines[-1][len("error: "):]


@pytest.fixture(scope="session")
def cli(girl_bin: Path) -> Cli:
    return Cli(girl_bin)


def demo_args(demos: Dict[str, Any]) -> List[Any]:
    """The positional demonstration arguments of fit/jacobian from a demos dict."""
    return [demos["obs"], demos["acts"], demos["phi"], demos["episode_starts"]]


def write_policy(path: Path, policy: Dict[str, Any]) -> Path:
    """Writes a policy file with exactly `json.dumps`' text (what the bindings parse), so the
    command's messages carry the same line and column."""
    path.write_text(json.dumps(policy))
    return path


def savez(path: Path, demos: Dict[str, Any], **overrides: Optional[Any]) -> Path:
    """`np.savez` of the demonstration arrays (None drops an array)."""
    arrays = {k: demos[k] for k in ("obs", "acts", "phi", "episode_starts") if k in demos}
    if demos.get("terminal") is not None:
        arrays["terminal"] = demos["terminal"]
    arrays.update(overrides)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


@pytest.fixture(scope="session")
def lqr2(tmp_path_factory: pytest.TempPathFactory, cli: Cli) -> Dict[str, Any]:
    """The 2-D LQR demonstrations of `girl simulate lqr --weights 0.3,0.7 --episodes 300
    --seed 7`, written by the command (demos.csv, policy.json)."""
    out = tmp_path_factory.mktemp("lqr2")
    p = cli.run(
        "simulate", "lqr", "--dim", 2, "--weights", "0.3,0.7", "--episodes", 300,
        "--seed", 7, "--gamma", 0.9, "--out", out,
    )
    assert p.returncode == 0, p.stderr
    return {"dir": out, "csv": out / "demos.csv", "policy_file": out / "policy.json"}
