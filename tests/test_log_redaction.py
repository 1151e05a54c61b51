"""Logs and printed text without secrets: query strings, tokens, Prolific ids and credentials are redacted
in every encoding, on uvicorn's access log and the studio's own loggers; the experimenter token is printed
once, when it is made; error texts name no folder of the studio's disk."""

from __future__ import annotations

import io
import logging

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.redaction import RedactSecrets, install_log_redaction, redact, without_paths
from server.serve import announce
from server.settings import TOKEN_FILE, Settings

SECRET = "ZZSECRET7f3a9c1e"


@pytest.mark.parametrize(
    "line",
    [
        f'127.0.0.1:5 - "GET /study/demo/join?PROLIFIC_PID={SECRET}&SESSION_ID=x HTTP/1.1" 200',
        f'"GET /s/abc?token={SECRET} HTTP/1.1"',
        f"WebSocket /viser/abc?token={SECRET} [accepted]",
        f"next=/s/abc%3Ftoken%3D{SECRET}",  # a link inside a parameter, percent-encoded
        f"token%3D{SECRET}",
        f"token%253D{SECRET}",  # encoded twice
        f"%74oken={SECRET}",  # the key's own letters encoded
        f"participant_token={SECRET}",
        f"PROLIFIC_PID: {SECRET}",
        f'{{"SESSION_ID": "{SECRET}"}}',
        f"Authorization: Bearer {SECRET}",
        f"{{'authorization': 'Basic {SECRET}'}}",
        f"http://lab.example/study/demo/join?STUDY_ID={SECRET}",
        f"completion code: {SECRET}",
    ],
)
def test_redact_removes_the_secret_in_any_encoding(line):
    assert SECRET not in redact(line)
    assert SECRET.lower() not in redact(line).lower()


def test_redact_keeps_what_holds_no_secret():
    line = '127.0.0.1:5 - "GET /study/demo/instructions HTTP/1.1" 200 OK'
    assert redact(line) == line
    assert redact("Is it ready? and/or?") == "Is it ready? and/or?"
    assert redact('"GET /study/demo/join?PROLIFIC_PID=a HTTP/1.1"') == '"GET /study/demo/join?… HTTP/1.1"'


def _emit(logger_name: str, msg: str, *args) -> str:
    out = io.StringIO()
    handler = logging.StreamHandler(out)
    handler.addFilter(RedactSecrets())
    logger = logging.getLogger(logger_name)
    logger.addHandler(handler)
    old, logger.propagate = logger.propagate, False
    try:
        logger.warning(msg, *args)
    finally:
        logger.removeHandler(handler)
        logger.propagate = old
    return out.getvalue()


def test_the_filter_redacts_access_log_arguments_and_the_apps_formatted_lines():
    # uvicorn's access log: (client, method, path with query, http version, status) as arguments
    fields = ("127.0.0.1:5", "GET", f"/s/a?token={SECRET}", "1.1", 200)
    access = _emit("uvicorn.access", '%s - "%s %s HTTP/%s" %d', *fields)
    assert SECRET not in access and '"GET /s/a?… HTTP/1.1" 200' in access
    # the app's own: the secret is in an argument, the key in the format string
    app = _emit("server.test_redaction", "participant came back with token=%s", SECRET)
    assert SECRET not in app and "token=…" in app
    try:
        raise ValueError(f"bad link /study/x/join?PROLIFIC_PID={SECRET}")
    except ValueError:
        out = io.StringIO()
        handler = logging.StreamHandler(out)
        handler.addFilter(RedactSecrets())
        logger = logging.getLogger("studies.test_redaction")
        logger.addHandler(handler)
        logger.exception("failed")
        logger.removeHandler(handler)
    assert "Traceback" in out.getvalue() and SECRET not in out.getvalue()


def test_uvicorn_coloured_lines_are_redacted_too():
    """On a terminal uvicorn formats `color_message` with the record's arguments instead of `msg`."""
    from uvicorn.logging import DefaultFormatter

    record = logging.LogRecord("uvicorn.error", logging.INFO, __file__, 1, '%s - "WebSocket %s" [accepted]',
                               ("127.0.0.1:5", f"/s/a/ws?token={SECRET}"), None)  # fmt: skip
    record.color_message = '%s - "WebSocket %s" [\x1b[32maccepted\x1b[0m]'
    RedactSecrets().filter(record)
    line = DefaultFormatter("%(levelprefix)s %(message)s", use_colors=True).format(record)
    assert SECRET not in line and '"WebSocket /s/a/ws?…"' in line


def test_install_gives_the_studios_loggers_a_redacting_handler(capsys):
    logger = logging.getLogger("server")
    before, level = list(logger.handlers), logger.level
    try:
        install_log_redaction()
        install_log_redaction()  # idempotent: one handler, not two
        ours = [h for h in logger.handlers if getattr(h, "_dyad_studio", False)]
        assert len(ours) == 1 and any(isinstance(f, RedactSecrets) for f in ours[0].filters)
        logging.getLogger("server.test_redaction").info("joined /study/x/join?PROLIFIC_PID=%s", SECRET)
        err = capsys.readouterr().err
        assert "server.test_redaction: joined /study/x/join?…" in err and SECRET not in err
    finally:
        for handler in [h for h in logger.handlers if h not in before]:
            logger.removeHandler(handler)
        logger.setLevel(level)


def test_without_paths_names_files_relative_to_the_data_folder(tmp_path):
    data = tmp_path / "data"
    text = f"cannot read {data / 'recordings' / 'x.mcap'} in {data}"
    assert without_paths(text, data, None) == "cannot read recordings/x.mcap in ."


def test_the_experimenter_token_is_printed_only_when_it_is_made(tmp_path, capsys):
    settings = Settings(data_dir=tmp_path / "data", viser_port_start=0)
    with TestClient(create_app(settings)) as client:
        announce(client.app, settings)
    first = capsys.readouterr().out
    token = (tmp_path / "data" / TOKEN_FILE).read_text().strip()
    assert first.count(token) == 1 and "New experimenter token" in first
    assert (tmp_path / "data").stat().st_mode & 0o777 == 0o700
    with TestClient(create_app(settings)) as client:
        announce(client.app, settings)
        assert client.app.state.experimenter_token == token
    again = capsys.readouterr().out
    assert token not in again and f"in {tmp_path / 'data' / TOKEN_FILE}" in again
