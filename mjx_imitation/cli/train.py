"""``mjx-imitation train``: a config-driven training launch (the whole w_S sweep at once)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import re
import sys
import textwrap
from pathlib import Path

from mjx_imitation.cli import _signals
from mjx_imitation.cli._common import (check_output_dir, check_output_file, check_outputs_not_inputs, int_arg,
                                       output_errors)
from mjx_imitation.cli._terminal import StatusBar
from mjx_imitation.errors import ConfigError, UsageError
from mjx_imitation.progress import status_text

NAME = "train"


def add_parser(subparsers):
    p = subparsers.add_parser(
        NAME,
        help="learn the walk by the Kohl & Stone policy gradient, the whole w_S sweep at once",
        description="Run a config-driven training launch (configs/paper.yaml: the paper's sweep; "
        "configs/quick.yaml: a small one for 2 CPU cores; the packaged ones can be named: "
        "`train quick`, `train paper`). DIR receives config.yaml (resolved), "
        "orbax checkpoints, metrics.json and report.md with the figures. A killed run continues "
        "with --resume and ends exactly as an uninterrupted one.",
        epilog=_CONFIG_KEYS,  # filled in only when the help is printed (it imports the config)
        formatter_class=_KeepIndentedFormatter,
    )
    p.add_argument("config", metavar="CONFIG",
                   help="YAML config file, or the name of a packaged one (quick, paper)")
    p.add_argument("--out", required=True, metavar="DIR", help="run directory")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a config value, e.g. --set learning.num_policies=20 (repeatable; "
                   "the keys are listed below)")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--devices", metavar="N|all", help="devices to shard the sweep over (default 1)")
    p.add_argument("--no-report", action="store_true", help="do not draw the report at the end")
    p.add_argument("--rerun", action="append", metavar="SINK",
                   help="stream the run to rerun while it trains (repeatable, several sinks at "
                   "once): save:FILE.rrd (written whole, also when interrupted; outside DIR), "
                   "connect or connect:ADDR (a running viewer: PORT, HOST:PORT or its gRPC URL; "
                   "default rerun+http://127.0.0.1:9876/proxy), serve (gRPC + web viewer here; "
                   "serves on after the run until Ctrl-C) or spawn (needs a display). After every "
                   "learning update the learning curves per w_S (as `view DIR`); at every "
                   "checkpoint each group's best walk so far (timeline checkpoint_walk; see "
                   "--rerun-walks); at the end the final trial and each group's best walk (one "
                   "MuJoCo C trial per group). Needs rerun-sdk")
    p.add_argument("--rerun-walks", choices=("checkpoints", "end"), default=None,
                   help="with --rerun: replay the best walks at every checkpoint and at the end "
                   "(checkpoints, the default: one MuJoCo C trial per group and checkpoint, in the "
                   "training loop: about 0.1 s per walking step and group on a 2-core CPU), or "
                   "only at the end (end)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (compile notices, updates, ETA); warnings and errors "
                   "still go to stderr")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from mjx_imitation import train

    devices = None
    if args.devices is not None:
        devices = args.devices if args.devices == "all" else int_arg("--devices", args.devices)
    overrides = list(args.set or [])
    if devices is not None:
        overrides.append(f"devices={devices}")
    check_output_dir(args.out, "--out")
    sinks = None
    if args.rerun_walks is not None and not args.rerun:
        raise UsageError("train: --rerun-walks needs --rerun SINK (it says when a streamed run "
                         "replays its walks)")
    if args.rerun:
        from mjx_imitation import devices

        if devices.distributed_requested():
            raise UsageError("train: --rerun streams from one process; it cannot be used with "
                             "jax.distributed (run `view DIR` on the run directory instead)")
        sinks = rerun_sinks(args.rerun, args.out)
        check_outputs_not_inputs([("--rerun save", sinks.save)], [config_source(args.config)])
    try:
        # --rerun: the recording stays open while the report is drawn, then gets the final trial
        # and the best walks (and, with serve, is served until Ctrl-C)
        with output_errors(args.out), _live(sinks, args.out, args.rerun_walks or "checkpoints") as live:
            # progress lines on stdout unless --quiet; on a terminal a bar under them (stderr)
            with StatusBar(enabled=False if args.quiet else None) as status:
                log = quiet_log if args.quiet else (lambda m: status.line(m, sys.stdout))
                progress_fn = _progress(status if status.enabled else None, live)
                extra = {} if progress_fn is None else {"progress_fn": progress_fn}
                with _signals.terminations():  # SIGTERM saves the run as Ctrl-C does
                    train.train(config_source(args.config), args.out, overrides=overrides,
                                resume=args.resume, log=log, **extra)
            if not args.no_report:
                _write_report(args.out)
    except _signals.Terminated:
        print("terminated (SIGTERM)", file=sys.stderr)  # train's log said what it saved
        return 143  # 128 + SIGTERM, as a shell reports it
    if sinks is not None and sinks.save is not None:
        print(f"rerun recording: {sinks.save}")
    report = "" if args.no_report else ", report.md"
    print(f"run directory: {args.out} (metrics.json{report}, checkpoints/)")
    return 0


# What a quiet launch still says (quiet_log): its warnings and where an interrupted run stopped.
_ALWAYS_SHOWN = ("warning:", "interrupted at checkpoint")


def quiet_log(msg: str) -> None:
    """A ``log`` for :func:`train` that drops the progress lines and prints only warnings and the
    interrupt notice, on stderr (``mjx-imitation train --quiet``)."""
    if msg.startswith(_ALWAYS_SHOWN):
        print(msg, file=sys.stderr, flush=True)


def _progress(status, live):
    """train's ``progress_fn``: the terminal's bar (``status``, or None) and the live rerun
    recording (``live``, or None); None when neither."""
    if status is None and live is None:
        return None

    def progress_fn(info: dict) -> None:
        if status is not None:
            learn = info["phase"] == "learn"
            status.show(status_text("learn" if learn else "baseline fit", info["update"], info["of"],
                                    info.get("launch_eta_s" if learn else "phase_eta_s")))
        if live is not None:
            live(info)

    return progress_fn


def _write_report(out) -> None:
    """The evaluate step (a finished run: mjx_imitation.rundir.evaluation) and the report."""
    from mjx_imitation import devices

    if devices.is_primary():
        from mjx_imitation import report, rundir
        from mjx_imitation.rundir import evaluation as run_evaluation

        with output_errors(str(Path(out) / "report.md")):
            if rundir.RunDir(out).read_metrics().get("final") is not None:
                run_evaluation.evaluate(out, log=lambda m: print(f"evaluate: {m}"))
            report.write_report(out)
        print(f"report: {Path(out) / 'report.md'}")


_SINK_FORMS = "save:FILE.rrd, connect, connect:ADDR, serve or spawn"


def _rerun_flag(kind: str) -> str:
    return f"--rerun {kind}"


def rerun_sinks(specs: list[str], out):
    """``--rerun SINK`` options as checked sinks (``viz.check_sinks``), before any work: each SINK
    one of save:FILE.rrd, connect, connect:ADDR, serve, spawn, each kind at most once; the .rrd
    outside the run directory (a new run directory must be empty, and a failed launch removes what
    it made there). Raises UsageError (syntax) or ConfigError / OutputError (the sinks)."""
    from mjx_imitation import viz

    chosen: dict[str, str] = {}
    for spec in specs:
        kind, sep, value = spec.partition(":")
        if kind not in ("save", "connect", "serve", "spawn") or (kind in ("serve", "spawn") and sep) \
                or (kind == "save" and not value):
            raise UsageError(f"train: --rerun {spec!r}: expected {_SINK_FORMS}")
        if kind in chosen:
            raise UsageError(f"train: --rerun {kind} given twice (one of each kind; several kinds at once)")
        chosen[kind] = value
    sinks = viz.check_sinks(chosen.get("save"), "spawn" in chosen, chosen.get("connect"),
                            "serve" in chosen, command="train", flag=_rerun_flag)
    if sinks.save is not None:
        save, run_dir = sinks.save.absolute().resolve(), Path(out).absolute().resolve()
        if save == run_dir or run_dir in save.parents:
            raise ConfigError(f"train: --rerun save:{sinks.save} lies inside the run directory {out}; "
                              f"write it outside, e.g. save:{Path(out).with_suffix('.rrd')}")
        check_output_file(sinks.save, "--rerun save", (".rrd",))
    return sinks


def _live(sinks, out, walks: str = "checkpoints"):
    """The live rerun recording of ``train --rerun`` (viz.live_training), or nothing."""
    if sinks is None:
        return contextlib.nullcontext(None)
    from mjx_imitation import viz

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    return viz.live_training(sinks, out, say=say, walks=walks,
                             hold=lambda served: _signals.hold_until_interrupted(served, say,
                                                                            what="the training run"))


def config_source(text: str) -> Path:
    """A config file's path, or the packaged config of that name (``quick`` -> configs/quick.yaml).

    A file of that name in the current directory wins over the packaged config.
    """
    from mjx_imitation import package_data

    path = Path(text)
    if path.exists() or path.suffix or len(path.parts) != 1:
        return path
    packaged = package_data.config(text)
    if packaged is None:
        names = ", ".join(package_data.config_names())
        raise ConfigError(f"{text}: no such config file (and no packaged config of that name: {names})")
    return packaged


# --------------------------------------------------------------------------------------------
# The config keys, listed from the config dataclasses so that --help cannot fall behind them.

_CONFIG_KEYS = "<the config keys>"
_FIELD_DOC = re.compile(r"^\s*([a-z_][a-z0-9_]*(?:, [a-z_][a-z0-9_]*)*): (.+)$")


def _field_docs(cls) -> dict[str, str]:
    """The first sentence of each field's description in a dataclass docstring.

    The config dataclasses describe their fields as ``name: text`` lines (continued on indented
    lines); a line naming several fields (``a, b: text``) describes each of them.
    """
    docs: dict[str, str] = {}
    names: list[str] = []
    for line in (cls.__doc__ or "").splitlines():
        m = _FIELD_DOC.match(line)
        if m:
            names = m.group(1).split(", ")
            for n in names:
                docs[n] = m.group(2).strip()
        elif names and line.strip():
            for n in names:
                docs[n] += " " + line.strip()
        else:
            names = []
    return {n: _first_clause(text) for n, text in docs.items()}


def _first_clause(text: str) -> str:
    """``text`` up to its first '. ' or '; ' outside parentheses ("(Eq. 10: ...)" stays whole)."""
    depth = 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and ch in ".;" and (i + 1 == len(text) or text[i + 1] == " "):
            return text[:i]
    return text.rstrip(".;")


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    return str(value)


def config_keys(cls=None, prefix: str = "", default=None) -> list[tuple[str, str, str]]:
    """(key, default as YAML, description) of every leaf of TrainConfig, in declaration order."""
    from mjx_imitation import config

    cls = cls or config.TrainConfig
    default = default if default is not None else cls()
    docs = _field_docs(cls)
    rows = []
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            rows.extend(config_keys(type(value), key + ".", value))
        else:
            rows.append((key, _yaml_value(value), config.registry_help().get(key) or docs.get(f.name, "")))
    return rows


def config_keys_help(width: int = 100) -> str:
    """The key list for ``train --help``: ``key = default  description``, wrapped to ``width``."""
    rows = config_keys()
    col = max(len(f"{k} = {v}") for k, v, _ in rows if len(v) < 24) + 4
    lines = []
    for key, value, doc in rows:
        left = f"  {key} = {value}"
        wrapped = textwrap.wrap(doc, max(width - col, 30)) or [""]
        if len(left) + 2 > col:
            lines.append(left)
            lines.extend(" " * col + w for w in wrapped if w)
        else:
            lines.append((left.ljust(col) + wrapped[0]).rstrip())
            lines.extend(" " * col + w for w in wrapped[1:])
    return ("config keys (a config file's sections and keys, or --set KEY=VALUE with the value "
            "in YAML; a list is written in brackets, e.g. --set sweep.w_s=[0.5,0.6]); defaults:\n\n"
            + "\n".join(lines))


class _KeepIndentedFormatter(argparse.HelpFormatter):
    """argparse's formatter, except that paragraphs of indented lines (the key list) stay as written."""

    def _fill_text(self, text, width, indent):
        if text == _CONFIG_KEYS:
            text = config_keys_help()
        out = []
        for para in text.split("\n\n"):
            if para.startswith("  "):
                out.append("\n".join(indent + line for line in para.splitlines()))
            else:
                out.append(super()._fill_text(para, width, indent))
        return "\n\n".join(out)
