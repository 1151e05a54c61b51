"""`dyad review FILE.mcap`: the file's own app (token-checked review page, annotations into the run's
database when the file belongs to it), and a cut-off file refused until `--salvage` repairs it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.cli import build_parser
from server.review.cli import build_review_app, find_session, review_main
from studies.recording import SessionReader
from studies.recording.salvage import is_finished
from studies.run.runner import run_protocol

TOKEN = "token-of-the-review-cli-test"


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    run_protocol("demo", 0, out, participants=1, progress=False)
    return out


def test_the_cli_parses_review_and_resim():
    args = build_parser().parse_args(["review", "x.mcap", "--port", "9001", "--salvage"])
    assert (args.file, args.port, args.salvage) == ("x.mcap", 9001, True)
    args = build_parser().parse_args(["resim", "x.mcap", "--out", "y.mcap", "--config", '{"a": 1}'])
    assert (args.file, args.out, args.config) == ("x.mcap", "y.mcap", '{"a": 1}')


def test_a_run_folders_recording_is_served_with_annotations_into_its_database(run):
    (path,) = sorted(run.glob("*.mcap"))
    db, session_id = find_session(path)
    assert db is not None and session_id == 1
    db.close()
    app, key = build_review_app(path, TOKEN)
    try:
        with TestClient(app) as client:
            assert client.get(f"/review/{key}").status_code == 401
            page = client.get(f"/review/{key}", params={"token": TOKEN})
            assert page.status_code == 200 and f"/review/{key}/ws" in page.text
            assert client.get(f"/review/{key + 1}", params={"token": TOKEN}).status_code == 404
            body = {"reviewer": "dana", "kind": "bookmark", "start_s": 0.5}
            r = client.post(f"/api/recordings/{key}/annotations", json=body, params={"token": TOKEN})
            assert r.status_code == 201
            csv = client.get(f"/api/recordings/{key}/annotations.csv", params={"token": TOKEN}).text
            assert "dana,bookmark" in csv
    finally:
        app.state.reviews.close_all()
        app.state.review_db.close()


def test_a_lone_file_is_reviewed_with_annotations_off(run, tmp_path):
    lone = tmp_path / "lone.mcap"
    shutil.copyfile(sorted(run.glob("*.mcap"))[0], lone)
    assert find_session(lone) == (None, None)
    app, key = build_review_app(lone, TOKEN)
    try:
        with TestClient(app) as client:
            assert client.get(f"/review/{key}", params={"token": TOKEN}).status_code == 200
            body = {"reviewer": "dana", "kind": "bookmark", "start_s": 0.5}
            r = client.post(f"/api/recordings/{key}/annotations", json=body, params={"token": TOKEN})
            assert r.status_code == 422 and "no study database" in r.json()["detail"]
        assert app.state.reviews.get(key).panels.annotation_list is None
    finally:
        app.state.reviews.close_all()


def test_a_cut_off_file_is_refused_until_salvaged(run, tmp_path, capsys):
    whole = sorted(run.glob("*.mcap"))[0]
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])  # torn mid-file, as a crash leaves it
    assert review_main(str(cut)) == 2
    assert "--salvage" in capsys.readouterr().err
    assert review_main(str(tmp_path / "missing.mcap")) == 2
    assert not is_finished(cut)
    from studies.recording.salvage import salvage

    salvage(cut)  # what --salvage does before serving
    with SessionReader(cut) as reader:
        assert reader.recovered
    app, key = build_review_app(cut, TOKEN)
    try:
        with TestClient(app) as client:
            assert client.get(f"/review/{key}", params={"token": TOKEN}).status_code == 200
            viewer = app.state.reviews.get(key)
            with SessionReader(whole) as reader:
                assert viewer.index.recovered and viewer.index.end < reader.time_range()[1]
    finally:
        app.state.reviews.close_all()


def test_export_writes_a_self_contained_page_of_an_interval(run, tmp_path):
    from server.review.cli import export_main

    path = sorted(run.glob("*.mcap"))[0]
    page = tmp_path / "share.html"
    assert export_main(str(path), str(page), 0.5, 1.5, 5.0) == 0
    html = page.read_text()
    assert "__VISER_EMBED_DATA__" in html and html.lstrip().lower().startswith("<!doctype html")
    assert export_main(str(path), str(tmp_path / "bad.html"), 3.0, 1.0, 5.0) == 2
    assert not (tmp_path / "bad.html").exists()
    args = build_parser().parse_args(["review", "x.mcap", "--export", "p.html", "--start", "1", "--end", "2"])
    assert (args.export, args.start, args.end, args.fps) == ("p.html", 1.0, 2.0, 10.0)
