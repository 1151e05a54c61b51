"""The optional `[study]` section of a protocol: what participants see and where they go when done.

[study]
title* = ""            # shown to participants on every page (else the protocol's description)
completion_url* = ""   # http(s) URL the completion page sends them to once their data is saved;
                       # "{code}" in it becomes the completion code (Prolific:
                       # "https://app.prolific.com/submissions/complete?cc={code}")
completion_code* = ""  # one code for every participant (a Prolific study's); else each their own
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any
from urllib.parse import quote, urlsplit

from studies.protocols.table import Table

STUDY_KEYS = ("title", "completion_url", "completion_code")
CODE_PATTERN = re.compile(r"[A-Za-z0-9_-]{1,64}")


@dataclass(frozen=True)
class StudySpec:
    title: str = ""
    completion_url: str = ""
    completion_code: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Only the keys set: a protocol without [study] keeps its hash."""
        return {k: v for k, v in (("title", self.title), ("completion_url", self.completion_url),
                                  ("completion_code", self.completion_code)) if v}  # fmt: skip

    def completion_link(self, code: str) -> str:
        """The completion URL with the code put in (URL-quoted); "" when the protocol sets none."""
        return self.completion_url.replace("{code}", quote(code, safe="")) if self.completion_url else ""


def parse_study(t: Table) -> StudySpec:
    title = t.string("title", "").strip()
    url = t.string("completion_url", "").strip()
    if url:
        parts = urlsplit(url.replace("{code}", "CODE"))
        allowed = 'an absolute http(s) URL, "{code}" where the completion code goes'
        if parts.scheme not in ("http", "https") or not parts.netloc or any(c in url for c in ' "<>\\'):
            t.fail("completion_url", f"not an absolute http(s) URL: {url!r}", allowed)
        if re.sub(r"\{code\}", "", url).count("{") or re.sub(r"\{code\}", "", url).count("}"):
            t.fail("completion_url", f"only {{code}} may stand in braces: {url!r}", allowed)
    code = t.string("completion_code", "").strip()
    if code and not CODE_PATTERN.fullmatch(code):
        t.fail("completion_code", f"invalid code {code!r}", "1 to 64 letters, digits, '-' or '_'")
    return StudySpec(title, url, code)
