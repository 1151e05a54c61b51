"""`dyad serve` and `dyad review` from a bare environment: they start, answer HTTP, and SIGINT (Ctrl-C) or
SIGTERM ends them quietly, exit status 0 and no traceback, after closing what they hold."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import httpx
import pytest
from test_cli import DYAD, bare_env, free_port
from waiting import wait_for

from studies.recording.salvage import is_finished
from studies.run.runner import run_protocol


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    run_protocol("demo", 0, out, participants=1, progress=False)
    (path,) = sorted(out.glob("*.mcap"))
    return path


def start(args: list[str], tmp: Path, **env: str) -> tuple[subprocess.Popen, Path]:
    """The installed `dyad` in a bare environment, its output in files (a pipe nobody reads would block it)."""
    (tmp / "home").mkdir(exist_ok=True)
    (tmp / "work").mkdir(exist_ok=True)
    err = tmp / "stderr.txt"
    with open(tmp / "stdout.txt", "w") as out_f, open(err, "w") as err_f:
        proc = subprocess.Popen(
            [str(DYAD), *args], cwd=tmp / "work", env=bare_env(tmp / "home", **env), stdout=out_f, stderr=err_f
        )
    return proc, err


def wait_until_it_answers(url: str, proc: subprocess.Popen, err: Path, timeout_s: float) -> None:
    def answers() -> bool:
        assert proc.poll() is None, f"exited {proc.returncode} before answering:\n{err.read_text()}"
        try:
            httpx.get(url, timeout=2.0)
            return True
        except httpx.TransportError:  # not listening yet
            return False

    try:
        wait_for(answers, timeout_s, f"{url} to answer", every=0.2)
    except AssertionError:
        if proc.poll() is not None:  # it exited: that assertion says so
            raise
        proc.kill()
        proc.wait()
        raise AssertionError(f"{url} did not answer within {timeout_s} s:\n{err.read_text()}") from None


def stop_quietly(proc: subprocess.Popen, err: Path, sig: signal.Signals, timeout_s: float = 60) -> str:
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail(f"still running {timeout_s} s after {sig.name}:\n{err.read_text()}")
    stderr = err.read_text()
    assert rc == 0, f"exit {rc} after {sig.name}:\n{stderr}"
    assert "Traceback" not in stderr, stderr
    return stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_review_ends_quietly_on_a_signal(recording, tmp_path, sig):
    port = free_port()
    proc, err = start(["review", str(recording), "--port", str(port)], tmp_path)
    wait_until_it_answers(f"http://127.0.0.1:{port}/review/1", proc, err, timeout_s=60)
    stop_quietly(proc, err, sig)
    assert is_finished(recording)  # untouched


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_serve_ends_quietly_on_a_signal_with_its_demo_session_recorded(tmp_path, sig):
    port, viser = free_port(), free_port()
    proc, err = start(["serve", "--port", str(port), "--data", "data"], tmp_path, DYAD_VISER_PORT_START=str(viser))
    wait_until_it_answers(f"http://127.0.0.1:{port}/docs", proc, err, timeout_s=120)
    assert "/s/" in (tmp_path / "stdout.txt").read_text()  # the demo session's participant link was printed
    stop_quietly(proc, err, sig)
    recordings = list((tmp_path / "work" / "data").rglob("*.mcap"))
    assert recordings and all(is_finished(p) for p in recordings)  # the demo session was closed, not cut off
