"""`dyad report`: the report builds from a headless run of each protocol, and says what the files say.

Each protocol runs once per test session: `demo` (~1 s) and `pick_and_place` (~30 s) in full;
`declarative` (~20 s), `gaze` and `pointing` (~4 s each) shortened to one episode a phase and one
participant a role. The checks read the database with sqlite3 and the recordings with the mcap library
directly, not through the report's own loaders.
"""

import base64
import csv
import json
import re
import shutil
import sqlite3
import xml.etree.ElementTree as ET
from collections import Counter
from html.parser import HTMLParser
from pathlib import Path

import pytest
from mcap.reader import make_reader
from PIL import Image

from server.cli import main as dyad
from studies.protocols.protocol import list_protocols, load_named
from studies.report.build import ReportError, build_report
from studies.report.cognitive_map import bifurcation, read_map
from studies.report.data import load_study
from studies.report.stats import wilson_interval
from studies.run.runner import run_protocol

COMMON = {"reward_per_episode", "success_vs_baseline"}
FIGURES = {
    "demo": COMMON | {"group_comparison"},  # training against test participants
    "pick_and_place": COMMON | {"map_potentials", "recruited_states"},
    "declarative": COMMON | {"decision_boundary"},
    "gaze": COMMON | {"group_comparison"},  # one training and one test participant
    "pointing": COMMON | {"group_comparison"},
}
FULL = ("demo", "pick_and_place")  # run as they are; the others shortened (one episode a phase)
PROTOCOLS = ["demo", "pick_and_place", "declarative"] + [p for p in ("gaze", "pointing") if p in list_protocols()]


def _shortened(name: str, folder: Path) -> Path:
    """A protocol with one episode a phase and at most one participant a role: same stages, learner
    and participants' profiles."""
    text = load_named(name).source.read_text()
    text, n = re.subn(r"(?m)^episodes = \d+$", "episodes = 1", text)
    text = re.sub(r"(?m)^(training|test) = (\d+)$", lambda m: f"{m[1]} = {min(int(m[2]), 1)}", text)
    assert n >= 3
    (folder / name).mkdir()
    path = folder / name / f"{name}.toml"  # the protocol's name is its file's stem
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """protocol -> the folder of its headless run (run lazily, once per test session)."""
    base = tmp_path_factory.mktemp("runs")
    (base / "protocols").mkdir()
    done: dict[str, Path] = {}

    def get(protocol: str) -> Path:
        if protocol not in done:
            ref = protocol if protocol in FULL else str(_shortened(protocol, base / "protocols"))
            run_protocol(ref, 0, base / protocol, progress=False)
            done[protocol] = base / protocol
        return done[protocol]

    return get


@pytest.fixture(scope="session")
def reports(runs, tmp_path_factory):
    """protocol -> (run folder, the path of its report.html), each built once."""
    built: dict[str, tuple[Path, Path]] = {}

    def get(protocol: str) -> tuple[Path, Path]:
        if protocol not in built:
            run = runs(protocol)
            built[protocol] = run, build_report(run, tmp_path_factory.mktemp(f"report_{protocol}"))
        return built[protocol]

    return get


def _db_episodes(run: Path) -> list[sqlite3.Row]:
    con = sqlite3.connect(run / "dyad.db")
    con.row_factory = sqlite3.Row
    study = con.execute("SELECT max(id) FROM studies").fetchone()[0]
    rows = con.execute(
        "SELECT e.*, s.id AS sid, s.mcap_path FROM episodes e JOIN sessions s ON s.id = e.session_id "
        "JOIN participants p ON p.id = s.participant_id WHERE p.study_id = ? ORDER BY s.id, e.episode_index",
        (study,),
    ).fetchall()
    con.close()
    return rows


def _csv(out: Path, name: str = "episodes.csv") -> list[dict[str, str]]:
    with (out / name).open() as f:
        return list(csv.DictReader(f))


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images: dict[str, str] = {}
        self.tables: dict[str, int] = {}
        self._table = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images[a["data-figure"]] = a["src"]
        elif tag == "table":
            self._table = a.get("id")
            self.tables[self._table] = 0
        elif tag == "tr" and self._table:
            self.tables[self._table] += 1


def _mcap_messages(path: str, topic: str) -> list[dict]:
    with open(path, "rb") as f:
        return [json.loads(m.data) for _s, _c, m in make_reader(f).iter_messages(topics=[topic])]


@pytest.mark.slow
@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_the_report_builds_from_a_headless_run_of_each_protocol(protocol, reports):
    run, page = reports(protocol)
    out = page.parent
    assert page.name == "report.html"
    db = _db_episodes(run)
    rows = _csv(out)
    assert len(rows) == len(db) > 0  # one row per episode of the database, in its order
    for row, ep in zip(rows, db, strict=True):
        assert (row["phase"], row["outcome"], int(row["episode"])) == (ep["phase"], ep["outcome"], ep["episode_index"])
        assert float(row["reward"]) == ep["reward"] and float(row["started_at_s"]) == ep["started_at_sim"]
        assert row["success"] == ("" if ep["success"] is None else ("true" if ep["success"] else "false"))
    figures = {p.stem: p for p in (out / "figures").iterdir()}
    if protocol in FIGURES:
        assert set(figures) == FIGURES[protocol], sorted(figures)
    for path in figures.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with Image.open(path) as im:
            im.verify()
    parsed = _Page()
    parsed.feed(page.read_text())
    assert set(parsed.images) == {f"figures/{p.name}" for p in figures.values()}
    for rel, src in parsed.images.items():  # embedded: the page stands alone, and holds these very files
        assert base64.b64decode(src.split(",", 1)[1]) == (out / rel).read_bytes()
    sessions = {ep["sid"] for ep in db}
    assert parsed.tables["sessions"] == len(sessions) + 1  # the header and a row per session
    assert parsed.tables["episodes"] == len(db) + 1
    html = page.read_text()
    study_hash = json.loads((run / "summary.json").read_text())["protocol_hash"]
    assert study_hash in html and "episodes.csv" in html


@pytest.mark.slow
@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_the_csv_says_what_summary_json_and_the_recordings_say(protocol, reports):
    run, page = reports(protocol)
    rows = _csv(page.parent)
    summary = json.loads((run / "summary.json").read_text())
    for phase, expected in summary["phases"].items():
        mine = [r for r in rows if r["phase"] == phase]
        judged = [r["success"] == "true" for r in mine if r["success"]]
        assert len(mine) == expected["episodes"]
        assert dict(Counter(r["outcome"] for r in mine)) == expected["outcomes"]
        assert round(sum(float(r["reward"]) for r in mine) / len(mine), 6) == expected["mean_reward"]
        assert (round(sum(judged) / len(judged), 6) if judged else None) == expected["success_rate"]
    for mcap in {ep["mcap_path"] for ep in _db_episodes(run)}:
        mine = [r for r in rows if r["session"] == re.search(r"_s(\d+)\.mcap$", mcap).group(1)]
        inputs = _mcap_messages(mcap, "/human_inputs")
        assert sum(int(r["human_inputs"]) for r in mine) == len(inputs)
        decisions = _mcap_messages(mcap, "/learner/decisions")
        rewards = sum(e["event"] == "reward" for d in decisions for e in d["details"].get("events", []))
        assert sum(int(r["learner_rewards"]) for r in mine) == rewards
        assert sum(int(r["learner_decisions"]) for r in mine) == len(decisions)
    if protocol == "pick_and_place":
        assert sum(int(r["learner_rewards"]) for r in rows) > 0  # the teacher's white card, seen by the robot
        record = read_map(load_study(run))
        assert len(record.recruited_at) == len(record.positions) == summary["states"]  # the learner's own count
        a, branch = bifurcation(record)
        ys = [record.positions[int(name.split("->")[1])][1] - record.positions[a][1] for name in branch]
        assert min(ys) < 0 < max(ys)  # A's transitions lead towards both boxes (002 Fig. 5)


def test_svg_figures_and_a_moved_studio_data_folder_with_a_live_session(runs, tmp_path):
    """A data folder (dyad.db, recordings/) copied elsewhere: recordings are found by name; one gone and
    one still being written are said so in the session table, and the report still builds."""
    data = tmp_path / "data"
    (data / "recordings").mkdir(parents=True)
    shutil.copy(runs("demo") / "dyad.db", data / "dyad.db")
    mcaps = sorted(runs("demo").glob("*.mcap"))  # sessions 1, 2, 3
    for m in mcaps[1:]:
        shutil.copy(m, data / "recordings" / m.name)
    live = data / "recordings" / mcaps[2].name  # session 3 still running: its file has no index yet
    live.write_bytes(live.read_bytes()[: live.stat().st_size // 2])
    with sqlite3.connect(data / "dyad.db") as con:  # where the studio wrote them, on another machine
        for sid, path in con.execute("SELECT id, mcap_path FROM sessions").fetchall():
            con.execute("UPDATE sessions SET mcap_path = ? WHERE id = ?", (f"/elsewhere/{Path(path).name}", sid))
        con.execute("UPDATE sessions SET status = 'running' WHERE id = 3")
    page = build_report(data, tmp_path / "out", study="demo-seed0-run0", fmt="svg")
    for svg in (tmp_path / "out" / "figures").iterdir():
        assert svg.suffix == ".svg" and ET.parse(svg).getroot().tag.endswith("svg")
    sessions = _csv(tmp_path / "out", "sessions.csv")
    assert [s["recording"] for s in sessions] == ["recording missing", mcaps[1].name, "recording still being written"]
    assert sessions[2]["status"] == "running" and sessions[2]["episodes"] == "2"  # its rows are reported
    rows = _csv(tmp_path / "out")
    assert [r["human_inputs"] != "" for r in rows] == [False, False, True, True, False, False]
    assert "recording missing" in page.read_text()
    again = build_report(data, tmp_path / "again", study="demo-seed0-run0", fmt="svg")
    assert again.read_text() == page.read_text()  # same files, same report


def test_bad_sources_studies_and_formats_are_clear_errors(runs, tmp_path, capsys):
    with pytest.raises(ReportError, match="no dyad.db there"):
        build_report(tmp_path, tmp_path / "out")
    with pytest.raises(ReportError, match=r"no study '9'; studies: 1 \(demo-seed0-run0\)"):
        build_report(runs("demo"), tmp_path / "out", study=9)
    with pytest.raises(ReportError, match="formats: png, svg"):
        build_report(runs("demo"), tmp_path / "out", fmt="jpg")
    assert dyad(["report", str(tmp_path)]) == 2
    assert "no dyad.db there" in capsys.readouterr().err
    assert dyad(["report", str(runs("demo")), "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "report.html").is_file() and (tmp_path / "cli" / "figures").is_dir()


def test_wilson_intervals_match_reference_values():
    # Reference values: Wilson (1927) score interval, z = 1.96 (e.g. Newcombe 1998, Table I).
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(3, 4) == pytest.approx((0.3006, 0.9544), abs=1e-4)
    low, high = wilson_interval(10, 10)
    assert high == 1.0 and low == pytest.approx(0.7225, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="within 0..n"):
        wilson_interval(5, 4)


def test_dyad_report_finds_a_study_of_the_studios_data_folder_by_name(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert dyad(["report", "demo-seed0-run0"]) == 2  # no ./data yet
    assert "no ./data/dyad.db" in capsys.readouterr().err
    shutil.copytree(runs("demo"), tmp_path / "data")
    assert dyad(["report", "demo-seed0-run0", "--format", "svg"]) == 0
    page = tmp_path / "data" / "reports" / "demo-seed0-run0" / "report.html"
    assert f"report: {Path('data/reports/demo-seed0-run0/report.html')}" in capsys.readouterr().out
    assert page.is_file() and "demo-seed0-run0" in page.read_text() and ".svg" in page.read_text()


def test_reports_built_at_once_from_two_threads_equal_one_built_alone(runs, tmp_path):
    """The studio's dashboard may build reports from several request threads: no shared figure state."""
    from concurrent.futures import ThreadPoolExecutor

    alone = build_report(runs("demo"), tmp_path / "alone")
    with ThreadPoolExecutor(2) as pool:
        pages = list(pool.map(lambda k: build_report(runs("demo"), tmp_path / f"thread{k}"), range(2)))
    for page in pages:
        assert page.read_text() == alone.read_text()
