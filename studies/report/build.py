"""`build_report(source, out)`: a study's figures, tables and report.html, read back from its files.

    source/   a `dyad run --out` folder or a `dyad serve --data` folder (its dyad.db and recordings)
    out/      report.html, episodes.csv (one row per episode), sessions.csv, figures/*.png|svg

Which figures a study gets follows from its data: reward per episode always; success against chance
where episodes are judged; a comparison where there are several groups, profiles or roles; the
cognitive map's potentials and recruited states where the recordings hold them; the decision boundary
where the episodes hold the ball's position (docs/report.md).
"""

from __future__ import annotations

from pathlib import Path

from studies.report.answers import ANSWER_COLUMNS, answer_rows
from studies.report.chance import Chance, chance_levels, protocol_of
from studies.report.data import ReportError, StudyData, choose_study, database_path, list_studies, load_study
from studies.report.figures import FORMATS, group_comparison, reward_per_episode, success_vs_baseline
from studies.report.html import render
from studies.report.learner_figures import decision_boundary, map_potentials, recruited_states
from studies.report.tables import EPISODE_COLUMNS, SESSION_COLUMNS, episode_rows, session_rows, write_csv
from studies.report.telemetry import TelemetryThresholds
from studies.storage.private_files import make_tree_private

__all__ = ["ReportError", "build_report", "default_out", "draw_figures"]

CAPTIONS = {
    "reward_per_episode": "Accumulated reward per episode in study order (cf. 001 Figs. 3, 4, 6).",
    "success_vs_baseline": "Success rate per phase with 95 % Wilson intervals against each phase's chance level, "
    "from the protocol (cf. 000 Fig. 7).",
    "group_comparison": "Groups, profiles or roles compared: success and reward (cf. 000 Figs. 8, 10).",
    "map_potentials": "Cognitive map: transition potentials across rewards and the reversal (cf. 002 Fig. 5).",
    "recruited_states": "Recruited states in the workspace and the map's growth (cf. 002 Figs. 6, 7).",
    "decision_boundary": "Where the object was, reached or not (grasped: 001; touched: 000's arm-length stage), "
    "and the boundary the learner drew (cf. 001 Fig. 5).",
}


def study_chances(study: StudyData) -> dict[str, Chance]:
    """Each phase's chance level, from the study's protocol file (empty when it is not at hand)."""
    s = study.study
    return chance_levels(protocol_of(study.source, s.protocol_name, s.protocol_hash))


def draw_figures(
    study: StudyData, rows: list[dict], figures: Path, fmt: str, chances: dict[str, Chance] | None = None
) -> list[tuple[Path, str]]:
    """Every figure the data allow, as (path, caption)."""
    chances = study_chances(study) if chances is None else chances
    drawn = [
        reward_per_episode(rows, figures, fmt),
        success_vs_baseline(rows, figures, fmt, chances),
        group_comparison(rows, figures, fmt, chances),
        map_potentials(study, figures, fmt),
        recruited_states(study, figures, fmt),
        decision_boundary(study, rows, figures, fmt),
    ]
    return [(p, CAPTIONS[p.stem]) for p in drawn if p is not None]


def build_report(
    source: Path,
    out: Path,
    *,
    study: str | int | None = None,
    fmt: str = "png",
    include_pilots: bool = False,
    telemetry: TelemetryThresholds | None = None,
) -> Path:
    """Build the report of one study of `source` into `out`; returns the path of report.html.

    `study` is a study id or name (default: the folder's latest study); `fmt` is "png" or "svg". The
    experimenter's own sessions (pilots) are left out unless `include_pilots`. `telemetry`: the data-quality
    flags' thresholds (default: TelemetryThresholds(); the studio passes its own settings').
    Raises ReportError for a folder without a database, an unknown study or one with no episode.
    """
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r}; formats: {', '.join(FORMATS)}")
    data = load_study(Path(source), study, include_pilots)
    rows = episode_rows(data)
    if not rows:
        pilots = f" ({data.pilots_left_out} pilot sessions left out: include them to see theirs)"
        raise ReportError(  # the study, not the folder: the studio shows this to the experimenter's browser
            f"study {data.study.id} ({data.study.name}) has no finished episode yet"
            + (pilots if data.pilots_left_out else "")
        )
    out = Path(out)
    figures_dir = out / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    for old in figures_dir.iterdir():  # a rebuilt report shows only what its data draw now
        if old.suffix in (".png", ".svg") and old.stem in CAPTIONS:
            old.unlink()
    sessions = session_rows(data, rows)
    write_csv(out / "episodes.csv", rows, EPISODE_COLUMNS)
    write_csv(out / "sessions.csv", sessions, SESSION_COLUMNS)
    write_csv(out / "answers.csv", answer_rows(data.study, data.answers), ANSWER_COLUMNS)  # questionnaires
    chances = study_chances(data)
    figures = draw_figures(data, rows, figures_dir, fmt, chances)
    page = out / "report.html"
    page.write_text(render(data, rows, sessions, figures, out, SESSION_COLUMNS, chances, telemetry))
    make_tree_private(out)  # people's data: folders 0700, files 0600
    return page


def default_out(source: Path, study: str | int | None = None) -> Path:
    """Where `dyad report` writes without --out: `<source>/reports/<study name>`."""
    from studies.storage.database import open_database

    db = open_database(f"sqlite:///{database_path(Path(source)).resolve()}")
    try:
        return Path(source) / "reports" / choose_study(list_studies(db), study, Path(source)).name
    finally:
        db.close()
