"""The `dyad` command line. Subcommands import what they need when they run, so `dyad --help` is instant.

Errors take one path (`main`): a known error (server/cli_errors.py) prints `dyad <cmd>: <message>` as one
line on stderr and exits 2, as a bad argument does; SIGINT and SIGTERM end `serve` and `review` quietly.
"""

from __future__ import annotations

import argparse
import sys

QUIET_ON_INTERRUPT = ("serve", "review")  # servers: Ctrl-C is how they are meant to stop


def _worlds(args: argparse.Namespace) -> int:
    from sim.scenarios import SCENARIOS

    width = max(len(n) for n in SCENARIOS)
    for name, spec in SCENARIOS.items():
        print(f"{name:<{width}}  {spec.robot:<7} {spec.description}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from server.cli_errors import CliError
    from sim.demo import run_demo
    from sim.gl import check_rendering

    if args.seed < 0:
        raise CliError(f"--seed must be an integer >= 0 (numpy SeedSequence entropy), not {args.seed}")
    check_rendering()  # before the pictures' folder is made
    return run_demo(args.out, seed=args.seed)


def _protocols(args: argparse.Namespace) -> int:
    from studies.protocols.protocol import list_protocols, load_named

    for name in list_protocols():
        p = load_named(name)
        summary = p.description.strip().splitlines()[0] if p.description else ""
        print(f"{name:<16} v{p.version:<6} {p.scenario:<18} {p.hash[:12]}  {summary}")
    return 0


SWEEP_ONLY = ("engine", "address", "database", "jobs")  # `dyad run` options that go with --seeds


def _run(args: argparse.Namespace) -> int:
    from server.cli_errors import CliError

    if args.seeds is None:
        given = [f"--{o}" for o in SWEEP_ONLY if getattr(args, o) is not None]
        if given:
            raise CliError(f"{', '.join(given)}: only with --seeds (a sweep), not with one --seed")
        from studies.run.runner import run_protocol

        summary = run_protocol(args.protocol, args.seed, args.out, args.participants, progress=not args.quiet)
        print(f"{summary['protocol']}: {summary['participants']} participants; summary in {args.out}/summary.json")
        return 0
    from studies.run.sweep import parse_seeds, run_sweep

    sweep = run_sweep(
        args.protocol, parse_seeds(args.seeds), args.out, engine=args.engine or "local", jobs=args.jobs,
        address=args.address, database=args.database, participants=args.participants, progress=not args.quiet,
    )  # fmt: skip
    status = [s["status"] for s in sweep["seeds"]]
    counts = ", ".join(f"{status.count(k)} {k}" for k in ("ran", "skipped", "failed") if k in status)
    print(f"{sweep['protocol']}: {len(status)} seeds ({counts}); sweep in {args.out}/sweep.json")
    failed = [str(s["seed"]) for s in sweep["seeds"] if s["status"] == "failed"]
    if failed:
        print(f"dyad run: seeds {', '.join(failed)} failed (see sweep.json); run again to redo them", file=sys.stderr)
    return 1 if failed else 0


def _report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.cli_errors import CliError
    from studies.report.build import build_report, default_out

    source, study = Path(args.source), args.study
    if not source.is_dir():  # not a folder: a study of the studio's data folder, by id or name
        if not Path("data/dyad.db").is_file():
            raise CliError(f"{args.source} is not a folder, and there is no ./data/dyad.db to find it in as a study")
        source, study = Path("data"), args.study or args.source
    out = Path(args.out) if args.out else default_out(source, study)
    from server.routes.telemetry import thresholds
    from server.settings import Settings

    limits = thresholds(Settings())  # the data-quality flags at the studio's DYAD_TELEMETRY_* settings
    page = build_report(source, out, study=study, fmt=args.format, include_pilots=args.include_pilots, telemetry=limits)
    print(f"report: {page}")
    return 0


def _serve(args: argparse.Namespace) -> int:
    from server.cli_errors import CliError
    from server.serve import serve
    from server.settings import Settings

    if args.address is not None and args.engine != "ray":
        raise CliError("--address: only with --engine ray (the Ray cluster the session hosts run on)")
    pairs = (("host", args.host), ("port", args.port), ("data_dir", args.data), ("ray_address", args.address))
    overrides = {k: v for k, v in pairs if v is not None}
    if args.engine is not None:  # local: a session host process each; ray: a Ray actor each
        overrides["session_hosts"] = {"local": "process", "ray": "ray"}[args.engine]
    serve(Settings(**overrides))
    return 0


def _review(args: argparse.Namespace) -> int:
    from server.review.cli import review_main

    if args.export:
        from server.review.cli import export_main

        return export_main(args.file, args.export, args.start, args.end, args.fps)
    return review_main(args.file, host=args.host, port=args.port, salvage=args.salvage)


def _resim(args: argparse.Namespace) -> int:
    from studies.run.resimulate import resimulate_main

    return resimulate_main(args.file, args.out, args.config, args.protocol)


EXPORT_FORMATS = ("lerobot", "bids", "parquet")  # studies.export.FORMATS, named here so --help imports nothing


def _export(args: argparse.Namespace) -> int:
    from studies.export import export

    export(args.source, args.format, args.out, study=args.study)
    print(f"{args.format}: {args.source} exported to {args.out}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a bad argument said in one line like every other error: `dyad run: ... (see ...)`."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: {message} (see `{self.prog} --help`)\n")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dyad-studio")
    except PackageNotFoundError:  # run from a checkout that was not installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dyad", description="Dyad Studio: people teach and help learning robots.")
    parser.add_argument("--version", action="version", version=f"dyad {_version()}", help="print the version")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("serve", help="run the studio: the API, live sessions and the participants' viewer")
    p.add_argument("--host", default=None, help="default 127.0.0.1 (DYAD_HOST)")
    p.add_argument("--port", type=int, default=None, help="default 8000 (DYAD_PORT)")
    p.add_argument("--data", default=None, help="data folder: database, recordings (default ./data)")
    p.add_argument(
        "--engine", choices=("local", "ray"), default=None,
        help="where live sessions run: a host process each (local, the default) or a Ray actor each (ray)",
    )  # fmt: skip
    p.add_argument("--address", default=None, help="with --engine ray: the Ray head (HOST:PORT; default a local Ray)")
    p.set_defaults(func=_serve)
    p = sub.add_parser("worlds", help="list the simulated scenarios")
    p.set_defaults(func=_worlds)
    p = sub.add_parser("demo", help="run every scenario with a simulated person and save pictures of it")
    p.add_argument("--out", default="data/demo", help="folder for the pictures (default: data/demo)")
    p.add_argument("--seed", type=int, default=0, help="seed of each scenario's reset (default: 0)")
    p.set_defaults(func=_demo)
    p = sub.add_parser("run", help="run a protocol headless with simulated participants")
    p.add_argument("protocol", help="a protocol name (see `dyad protocols`) or a .toml file")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--seed", type=int, default=None, help="default: the protocol's seed")
    which.add_argument("--seeds", default=None, metavar="A-B", help="a sweep: seeds A-B or a list (0,3,5-9)")
    p.add_argument("--out", required=True, help="folder for the MCAP files, dyad.db and summary.json")
    p.add_argument("--participants", type=int, default=None, help="run only the first N participants")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--engine", choices=("local", "ray"), default=None, help="with --seeds: local processes or Ray")
    p.add_argument("--address", default=None, help="with --engine ray: the Ray head (HOST:PORT; default a local Ray)")
    p.add_argument("--database", default=None, metavar="URL", help="with --seeds: default sqlite:///DIR/dyad.db")
    p.add_argument("--jobs", type=int, default=None, help="with --seeds: seeds at once (default: the CPU count)")
    p.set_defaults(func=_run)
    p = sub.add_parser("report", help="figures, tables and report.html of a study, from its database and recordings")
    p.add_argument("source", metavar="DIR_OR_STUDY", help="a `dyad run` or `dyad serve` folder, or a study of ./data")
    p.add_argument("--study", default=None, help="study id or name (default: the folder's latest study)")
    p.add_argument("--out", default=None, help="output folder (default: DIR/reports/<study name>)")
    p.add_argument("--format", choices=("png", "svg"), default="png", help="figure format (default: png)")
    p.add_argument(
        "--include-pilots", action="store_true", help="also the experimenter's own (pilot) sessions (default: left out)"
    )
    p.set_defaults(func=_report)
    p = sub.add_parser("protocols", help="list the study protocols")
    p.set_defaults(func=_protocols)
    p = sub.add_parser("review", help="serve a recorded session (.mcap) for review and print its URL")
    p.add_argument("file", help="the session's MCAP file")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1)")
    p.add_argument("--port", type=int, default=8010, help="port to listen on, 0..65535 (default: 8010)")
    p.add_argument("--salvage", action="store_true", help="repair a file cut off by a crash first (in place)")
    p.add_argument("--export", default=None, metavar="PAGE.html", help="write a self-contained playback page")
    p.add_argument("--start", type=float, default=None, help="with --export: from this time [s]")
    p.add_argument("--end", type=float, default=None, help="with --export: to this time [s]")
    p.add_argument("--fps", type=float, default=10.0, help="with --export: frames per second (default 10)")
    p.set_defaults(func=_review)
    p = sub.add_parser("resim", help="re-run a recording's human inputs through the world and learner")
    p.add_argument("file", help="the session's MCAP file")
    p.add_argument("--out", required=True, help="the re-simulated session's MCAP file")
    p.add_argument("--config", default=None, help="JSON (or a .json file) of learner config overrides: an ablation")
    p.add_argument(
        "--protocol", default=None, metavar="FILE.toml", help="the recorded protocol's file, when not found by name"
    )
    p.set_defaults(func=_resim)
    p = sub.add_parser("export", help="a run, sweep or study as a LeRobot v3 dataset, BIDS tables or Parquet tables")
    p.add_argument("source", metavar="SOURCE", help="a `dyad run` or `dyad serve` folder, a folder of them, or a study")
    p.add_argument("--format", required=True, choices=EXPORT_FORMATS, help="lerobot, bids or parquet")
    p.add_argument("--out", required=True, help="a new or empty folder for the export")
    p.add_argument("--study", default=None, help="study id or name (default: every study of the folder)")
    p.set_defaults(func=_export)
    return parser


def main(argv: list[str] | None = None) -> int:
    from server.cli_errors import EXIT_USAGE, message

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:  # Ctrl-C before a server's own handlers, or during a run
        if args.command in QUIET_ON_INTERRUPT:
            print("stopped", file=sys.stderr)
            return 0
        print(f"dyad {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        text = message(exc)
        if text is None:  # not a known error: a bug, whose traceback is wanted
            raise
        print(f"dyad {args.command}: {text}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
