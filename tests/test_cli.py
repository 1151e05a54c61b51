"""The `dyad` command line, run as a user runs it: the installed `dyad` in a bare environment (no MUJOCO_GL,
no DISPLAY, only PATH and HOME). Every subcommand starts there; every error a user met is one line
`dyad <cmd>: ...` on stderr with exit status 2, no traceback, and nothing written."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

DYAD = Path(sys.executable).parent / "dyad"


def bare_env(home: Path, **extra: str) -> dict[str, str]:
    return {"PATH": "/usr/bin:/bin", "HOME": str(home), **extra}


def dyad(*args: str, cwd: Path, home: Path, timeout: float = 120, **env: str) -> subprocess.CompletedProcess:
    """Run the installed `dyad` in a bare environment; home apart from cwd (caches go there, not into cwd)."""
    return subprocess.run(
        [str(DYAD), *args], cwd=cwd, env=bare_env(home, **env), capture_output=True, text=True, timeout=timeout
    )


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def files_under(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def assert_one_line_error(proc: subprocess.CompletedProcess, command: str, *words: str) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"dyad {command}: "), lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    return lines[0]


@pytest.fixture
def work(tmp_path) -> Path:
    (tmp_path / "home").mkdir()
    (tmp_path / "work").mkdir()
    return tmp_path / "work"


@pytest.fixture
def home(work) -> Path:
    return work.parent / "home"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """`dyad run demo` from a bare environment: its folder, shared by the tests that read a run."""
    base = tmp_path_factory.mktemp("bare")
    (base / "home").mkdir()
    proc = dyad(
        "run", "demo", "--seed", "1", "--out", "D", "--participants", "1", "--quiet", cwd=base, home=base / "home"
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (base / "D" / "summary.json").is_file()
    return base / "D"


@pytest.fixture(scope="module")
def recording(run_dir) -> Path:
    (path,) = sorted(run_dir.glob("*.mcap"))
    return path


# --- every subcommand starts from a bare environment -------------------------------------------------------


def test_worlds_and_protocols_list_from_a_bare_environment(work, home):
    worlds = dyad("worlds", cwd=work, home=home)
    assert worlds.returncode == 0 and "katana_pick_place" in worlds.stdout, worlds.stderr
    protocols = dyad("protocols", cwd=work, home=home)
    assert protocols.returncode == 0 and "demo" in protocols.stdout, protocols.stderr


def test_version_is_the_installed_distributions():
    proc = subprocess.run([str(DYAD), "--version"], env=bare_env(Path("/nonexistent")), capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"dyad {version('dyad-studio')}"


def test_a_run_from_a_bare_environment_renders_with_egl(run_dir):
    assert (run_dir / "dyad.db").is_file() and len(list(run_dir.glob("*.mcap"))) == 1


@pytest.mark.slow
def test_demo_from_a_bare_environment(work, home):
    proc = dyad("demo", "--out", "D", cwd=work, home=home)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (work / "D" / "katana_pick_place.png").is_file()


@pytest.mark.slow
def test_report_resim_and_export_of_a_bare_run(run_dir, recording, work, home):
    report = dyad("report", str(run_dir), "--out", str(work / "report"), cwd=work, home=home)
    assert report.returncode == 0, report.stderr
    assert (work / "report" / "report.html").is_file()
    resim = dyad("resim", str(recording), "--out", "re.mcap", cwd=work, home=home)
    assert resim.returncode == 0, resim.stderr
    assert '"identical": true' in resim.stdout and (work / "re.mcap").is_file()
    export = dyad("review", str(recording), "--export", "page.html", cwd=work, home=home)
    assert export.returncode == 0, export.stderr
    assert (work / "page.html").read_text().lstrip().lower().startswith("<!doctype html")


# --- one error path: one line, exit 2, nothing written -----------------------------------------------------


def test_resim_of_a_file_that_is_not_a_recording(work, home):
    (work / "notes.txt").write_text("not a recording\n")
    proc = dyad("resim", "notes.txt", "--out", "X.mcap", cwd=work, home=home)
    assert_one_line_error(proc, "resim", "notes.txt", "not an MCAP recording")
    assert files_under(work) == {"notes.txt"}


@pytest.mark.parametrize(("args", "env"), [(["--port", "99999"], {}), ([], {"DYAD_PORT": "abc"})])
def test_serve_with_a_port_out_of_range(work, home, args, env):
    proc = dyad("serve", *args, "--data", "data", cwd=work, home=home, **env)
    assert_one_line_error(proc, "serve", "0..65535", "DYAD_PORT")
    assert files_under(work) == set()


def test_serve_and_review_on_a_port_in_use_fail_before_writing(work, home, recording):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = str(held.getsockname()[1])
        serve = dyad("serve", "--port", port, "--data", "data", cwd=work, home=home)
        assert_one_line_error(serve, "serve", f"port {port}", "in use", "--port")
        assert serve.stdout == ""  # no links printed, no demo session
        cut = work / "cut.mcap"
        data = recording.read_bytes()
        cut.write_bytes(data[: len(data) // 2])
        review = dyad("review", "cut.mcap", "--port", port, "--salvage", cwd=work, home=home)
        assert_one_line_error(review, "review", f"port {port}", "in use")
    assert files_under(work) == {"cut.mcap"}
    assert cut.read_bytes() == data[: len(data) // 2]  # not salvaged: the port was checked first


@pytest.mark.parametrize("ref", ["missing.toml", "protocols/demo"])
def test_run_of_a_protocol_file_that_does_not_exist(work, home, ref):
    proc = dyad("run", ref, "--seed", "1", "--out", "o", cwd=work, home=home)
    assert_one_line_error(proc, "run", ref, "does not exist")
    assert files_under(work) == set()


@pytest.mark.parametrize(
    ("args", "words"),
    [(["--seed", "-5"], ["--seed", ">= 0"]), (["--seed", "1", "--participants", "0"], ["--participants", "1.."])],
)
def test_run_with_a_bad_seed_or_participant_count_writes_nothing(work, home, args, words):
    proc = dyad("run", "demo", *args, "--out", "o", cwd=work, home=home)
    assert_one_line_error(proc, "run", *words)
    assert files_under(work) == set()


@pytest.mark.parametrize(
    "args",
    [
        ["run", "demo", "--seed", "1", "--out", "o", "--participants", "1"],
        ["demo", "--out", "o"],
        ["serve", "--data", "o"],
    ],
    ids=["run", "demo", "serve"],
)
def test_no_opengl_backend_is_said_with_its_fix_before_anything_is_written(work, home, args):
    proc = dyad(*args, cwd=work, home=home, MUJOCO_GL="glfw", DYAD_PORT=str(free_port()))  # glfw: no display here
    assert_one_line_error(proc, args[0], "cannot render offscreen", "apt-get install libegl1", "MUJOCO_GL=osmesa")
    assert files_under(work) == set()


def test_demo_with_a_negative_seed_writes_nothing(work, home):
    proc = dyad("demo", "--seed", "-5", "--out", "o", cwd=work, home=home)
    assert_one_line_error(proc, "demo", "--seed", ">= 0")
    assert files_under(work) == set()


def test_a_bad_argument_is_one_line_too(work, home):
    proc = dyad("run", "demo", "--seed", "x", "--out", "o", cwd=work, home=home)
    assert_one_line_error(proc, "run", "--seed", "--help")
    assert files_under(work) == set()


def test_review_tells_a_file_that_is_not_mcap_from_one_cut_off(work, home, recording):
    (work / "notes.mcap").write_text("hello\n")
    proc = dyad("review", "notes.mcap", "--port", str(free_port()), cwd=work, home=home)
    assert_one_line_error(proc, "review", "notes.mcap", "not an MCAP recording")
    data = recording.read_bytes()
    (work / "cut.mcap").write_bytes(data[: len(data) // 2])
    proc = dyad("review", "cut.mcap", "--port", str(free_port()), cwd=work, home=home)
    assert "not an MCAP" not in assert_one_line_error(proc, "review", "cut off", "--salvage")
    assert files_under(work) == {"notes.mcap", "cut.mcap"}


def test_export_of_a_cut_off_file_names_the_command_that_repairs_it(work, home, recording):
    data = recording.read_bytes()
    (work / "cut.mcap").write_bytes(data[: len(data) // 2])
    proc = dyad("review", "cut.mcap", "--export", "page.html", cwd=work, home=home)
    line = assert_one_line_error(proc, "review", "cut off", "dyad review cut.mcap --salvage")
    assert "salvage()" not in line
    assert files_under(work) == {"cut.mcap"}


# --- the parser ---------------------------------------------------------------------------------------------


def test_every_option_of_every_subcommand_has_help():
    from server.cli import build_parser

    parser = build_parser()
    (subparsers,) = [a for a in parser._actions if a.choices and isinstance(a.choices, dict)]
    missing = [
        f"{name} {'/'.join(a.option_strings) or a.dest}"
        for name, sub in [("dyad", parser), *subparsers.choices.items()]
        for a in sub._actions
        if not isinstance(a, argparse._SubParsersAction) and not (a.help or "").strip()
    ]
    assert not missing, f"options without help: {missing}"


def test_errors_raised_in_process_take_the_same_path(capsys, tmp_path, monkeypatch):
    from server.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["report", "nothing-here"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["dyad report: nothing-here is not a folder, and there is no ./data/dyad.db to find it in as a study"]
    assert os.listdir(tmp_path) == []
