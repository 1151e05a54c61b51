"""The front page (`/`) and the API docs (`/docs`, `/redoc`) through TestClient: what the page links and
leaves out, and docs that load every asset from the app itself (the studio runs offline)."""

from __future__ import annotations

import re
from importlib.metadata import version
from pathlib import Path

from fastapi.testclient import TestClient

from server.app import create_app
from server.schemas import API_VERSION
from server.settings import Settings
from studies.protocols.protocol import list_protocols

TOKEN = "experimenter-token-for-the-front-page-tests"
PROTOCOLS = Path(__file__).resolve().parent / "protocols"
LINK = re.compile(r"""(?:src|href|spec-url)\s*=\s*["']([^"']*)["']|\burl:\s*["']([^"']*)["']""")


def studio(tmp_path: Path, **more) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", experimenter_token=TOKEN, **more)))


def study_links(page: str) -> set[str]:
    return set(re.findall(r'href="/study/([^/"]+)/join"', page))


def test_the_front_page_links_the_dashboard_docs_and_open_studies(tmp_path):
    with studio(tmp_path) as client:
        r = client.get("/")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        page = r.text
        for path in ("/dashboard", "/docs", "/redoc", "/openapi.json"):
            assert f'href="{path}"' in page
        assert study_links(page) == set(list_protocols())  # open_studies=None: every built-in protocol
        assert version("dyad-studio") in page and f"API version {API_VERSION}" in page
        assert TOKEN not in page and "token=" not in page
        assert r.headers["cache-control"] == "no-store"
        for path in study_links(page):  # each link leads to a consent page
            assert client.get(f"/study/{path}/join").status_code == 200


def test_only_the_studies_open_to_study_links_are_shown(tmp_path):
    with studio(tmp_path, open_studies=["demo"]) as client:
        page = client.get("/").text
        assert study_links(page) == {"demo"}
        assert "/study/pick_and_place/join" not in page
    with studio(tmp_path, open_studies=[]) as client:
        page = client.get("/").text
        assert study_links(page) == set() and "No protocol is open to study links here." in page


def test_protocols_of_the_lab_are_listed_escaped_and_broken_ones_left_out(tmp_path):
    lab = tmp_path / "lab"
    lab.mkdir()
    text = (PROTOCOLS / "study_path.toml").read_text()
    text = text.replace('name = "study_path"', 'name = "lab_study"')
    text = re.sub(r'(?m)^description = ".*"$', 'description = "<script>alert(1)</script> & \\"more\\""', text)
    (lab / "lab_study.toml").write_text(text)
    (lab / "broken.toml").write_text("format_version = [")  # not TOML: its link would only answer an error
    with studio(tmp_path, protocol_dir=lab, open_studies=["lab_study", "broken", "not_a_protocol"]) as client:
        page = client.get("/").text
        assert study_links(page) == {"lab_study"}
        assert (
            "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt; &amp; &#34;more&#34;" in page
        )


def test_the_api_docs_load_everything_from_the_app(tmp_path):
    with studio(tmp_path) as client:
        for page_path in ("/docs", "/redoc"):
            r = client.get(page_path)
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
            page = r.text
            assert not re.search(r"https?:|[\"'(]//", page), f"{page_path} names another host"
            refs = {a or b for a, b in LINK.findall(page)}
            assert "/openapi.json" in refs and len(refs) >= 3, refs
            for ref in refs:
                assert ref.startswith("/") and not ref.startswith("//"), ref
                got = client.get(ref)
                assert got.status_code == 200, ref
                kind = got.headers["content-type"]
                if ref.endswith(".js"):
                    assert kind.startswith(("text/javascript", "application/javascript")), (ref, kind)
                elif ref.endswith(".css"):
                    assert kind.startswith("text/css"), (ref, kind)
                elif ref == "/openapi.json":
                    assert kind.startswith("application/json") and got.json()["info"]["title"] == "Dyad Studio"
                else:  # the favicon
                    assert kind.startswith("image/"), (ref, kind)
        assert "/" not in client.get("/openapi.json").json()["paths"]  # a page, not an API route
