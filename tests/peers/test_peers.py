"""Peers' reference scripts: shipped in the package, found by import, checked before a
benchmark times anything, run through one helper."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mimetic import peers
from mimetic.cli import main


@pytest.mark.parametrize("name", sorted(peers.PEERS))
def test_each_script_ships_in_the_package_and_imports_nothing_from_mimetic(name: str) -> None:
    path = peers.script(name)
    assert path.is_file() and path.parent == Path(peers.__file__).parent
    tree = ast.parse(path.read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert "mimetic" not in imported  # it runs in the peer's venv, beside no mimetic
    assert re.search(r"python3? -m venv", ast.get_docstring(tree) or "")  # its set-up


def test_python_m_peers_prints_the_paths() -> None:
    done = subprocess.run([sys.executable, "-m", "mimetic.peers", "pusht"], check=True,
                          capture_output=True, text=True)
    assert Path(done.stdout.strip()) == peers.script("pusht")
    every = subprocess.run([sys.executable, "-m", "mimetic.peers"], check=True,
                           capture_output=True, text=True).stdout.splitlines()
    assert [line.split("\t")[0] for line in every] == sorted(peers.PEERS)
    bad = subprocess.run([sys.executable, "-m", "mimetic.peers", "nope"], capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "known: diffusion" in bad.stderr


def test_require_names_the_interpreter_the_missing_modules_and_the_set_up(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(peers.PeerUnavailable, match=r"no such interpreter.*mce_reference\.py"):
        peers.require(str(tmp_path / "python"), "mce")
    (tmp_path / "python").write_text("not a program")  # there, but not executable
    with pytest.raises(peers.PeerUnavailable, match=r"does not start \(.*Permission denied"):
        peers.require(str(tmp_path / "python"), "mce")
    monkeypatch.setitem(peers.PEERS, "fake", peers.Peer(
        "mce_reference.py", "a fake peer", ("numpy", "surely_no_such_module"),
        ("neither_this", "nor_that")))
    with pytest.raises(peers.PeerUnavailable,
                       match="cannot import surely_no_such_module, neither_this or nor_that"):
        peers.require(sys.executable, "fake")
    monkeypatch.setitem(peers.PEERS, "fake", peers.Peer("mce_reference.py", "a fake peer",
                                                        ("numpy",), ("json", "nor_that")))
    assert peers.require(sys.executable, "fake") == peers.script("mce")  # one of any_of will do
    with pytest.raises(KeyError, match="no peer 'other'"):
        peers.script("other")


def test_run_reads_the_last_json_line_and_reports_a_failure(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    script = tmp_path / "echo_reference.py"
    script.write_text("import json, sys\nrequest = json.load(sys.stdin)\n"
                      "print('chatter')\nif request.get('fail'):\n"
                      "    sys.exit('it broke: ' + sys.argv[1])\n"
                      "print(json.dumps({'got': request, 'args': sys.argv[1:]}))\n")
    monkeypatch.setitem(peers.PEERS, "echo", peers.Peer(script.name, "echo", ("json",)))
    monkeypatch.setattr(peers, "script", lambda name: script)
    assert peers.run(sys.executable, "echo", request={"a": 1}, args=["x"]) == {
        "got": {"a": 1}, "args": ["x"]}
    with pytest.raises(peers.PeerFailed, match=r"echo_reference\.py failed .*it broke: y"):
        peers.run(sys.executable, "echo", request={"fail": True}, args=["y"])
    script.write_text("print('no json here')\n")
    with pytest.raises(peers.PeerFailed, match="no JSON object"):
        peers.run(sys.executable, "echo")


BENCHES = [("bench", "diffusion", "diffusion_reference.py"),
           ("bench", "dmp", "dmp_reference.py"),
           ("bench", "irl", "mce_reference.py"),
           ("bench", "pusht", "pusht_reference.py"),
           ("bench", "irl-continuous", "irl_reference.py"),
           ("run", "irl-continuous", "irl_reference.py")]


@pytest.mark.parametrize(("command", "name", "script"), BENCHES)
def test_a_peer_that_cannot_run_fails_before_anything_is_timed(
        command: str, name: str, script: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """This interpreter lacks every peer (lerobot, movement_primitives/pydmps, imitation,
    gym-pusht): asked for one, each command exits 2 in two lines, naming the shipped script,
    and writes no run directory."""
    status = main([command, name, "--reference-python", sys.executable,
                   "--out-root", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 2, err
    assert "cannot import" in err and str(Path(peers.__file__).parent / script) in err
    assert not (tmp_path / "runs").exists()
