"""Where a rerun recording goes (``view`` and ``train --rerun``): a .rrd file, a spawned viewer, a
running viewer over gRPC (``connect``), a gRPC server with a web viewer (``serve``), several at once.

The sinks are checked before any work (:func:`check_sinks`: one-line ConfigErrors), then opened
together by :func:`recording`, which writes the .rrd into a temporary beside it and renames it once
the stream is closed, so a file under the asked name is always a complete recording.

rerun is imported only inside these functions (the GPU machines lack it): importing this module
never fails.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import sys
import warnings
from pathlib import Path
from typing import Callable, Iterator
from urllib.parse import quote, urlsplit

from mjx_imitation.errors import ConfigError, InputWarning

DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"  # rerun's own default (a viewer's server)
DEFAULT_GRPC_PORT = 9876  # --serve: this port if free, else a free one (as rerun does)
DEFAULT_WEB_PORT = 9090
_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
_PROBE_TIMEOUT_S = 2.0


@dataclasses.dataclass(frozen=True)
class Sinks:
    """The checked sinks of one recording (:func:`check_sinks`).

    save: the .rrd file (None: none); spawn: a viewer spawned here; connect: the gRPC URL of a
    running viewer (``rerun+http://HOST:PORT/proxy``; None: none); serve: host a gRPC server and a
    web viewer here, for as long as the process lives.
    """

    save: Path | None = None
    spawn: bool = False
    connect: str | None = None
    serve: bool = False


def _flag(kind: str) -> str:
    return f"--{kind}"


def has_display() -> bool:
    """Whether a viewer window could open here (X11/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def connect_url(text: str | None, *, command: str = "view",
                flag: Callable[[str], str] = _flag) -> str:
    """A viewer address as rerun's gRPC URL: None or "" -> rerun's default
    (``rerun+http://127.0.0.1:9876/proxy``), ``PORT`` -> ``rerun+http://127.0.0.1:PORT/proxy``,
    ``HOST:PORT`` -> ``rerun+http://HOST:PORT/proxy``, a ``rerun://``, ``rerun+http://`` or
    ``rerun+https://`` URL with the path ``/proxy`` as it is. Anything else is a ConfigError."""
    if text is None or text == "":
        return DEFAULT_CONNECT_URL
    bad = ConfigError(f"{command}: {flag('connect')} expects PORT, HOST:PORT or "
                      f"rerun+http://HOST:PORT/proxy, got {text!r}")
    text = str(text).strip()
    if text.isdigit():
        url = f"rerun+http://127.0.0.1:{text}/proxy"
    elif "://" not in text:
        host, sep, port = text.rpartition(":")
        if not sep or not host or not port.isdigit() or "/" in host:
            raise bad
        url = f"rerun+http://{host}:{port}/proxy"
    else:
        url = text
    if not url.startswith(_SCHEMES):
        raise bad
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise bad from None
    if not parts.hostname or parts.path.rstrip("/") != "/proxy" or (port is not None and not 0 < port < 65536):
        raise bad
    return url


def _host_port(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    default = 80 if url.startswith("rerun+http://") else 443
    return parts.hostname, parts.port or default


def _check_reachable(url: str, command: str, flag: Callable[[str], str]) -> None:
    """A TCP connection to the viewer's port, or a ConfigError (rerun itself would only fail after
    its 6 s of retries, while flushing)."""
    host, port = _host_port(url)
    try:
        socket.create_connection((host, port), timeout=_PROBE_TIMEOUT_S).close()
    except OSError as err:
        why = err.strerror or type(err).__name__
        raise ConfigError(f"{command}: {flag('connect')} {url}: no rerun viewer there ({why}); "
                          "start one with `rerun` (or give its address)") from None


def check_sinks(save=None, spawn: bool = False, connect: str | None = None, serve: bool = False, *,
                command: str = "view", flag: Callable[[str], str] = _flag,
                probe: bool = True) -> Sinks:
    """Refuse sinks that cannot be opened, before any work (each a one-line ConfigError): none at
    all; ``spawn`` without a display; ``save`` not a .rrd file name, or a directory; a ``connect``
    address that is not one (:func:`connect_url`; ``connect=""`` is rerun's default address) or,
    with ``probe``, where no viewer listens; ``spawn`` with ``connect`` to the spawned viewer's own
    address (the same viewer twice). ``command`` and ``flag`` name the options in the messages
    (``train`` says ``--rerun save`` for ``--save``).
    """
    if save is None and not spawn and connect is None and not serve:
        raise ConfigError(f"{command}: give {flag('save')} FILE.rrd, {flag('connect')} [ADDR], "
                          f"{flag('serve')} or {flag('spawn')} (where the recording goes)")
    if spawn and not has_display():
        raise ConfigError(f"{command}: {flag('spawn')} needs a display (no DISPLAY or WAYLAND_DISPLAY "
                          f"here); use {flag('save')} FILE.rrd and open it with `rerun FILE.rrd` "
                          f"elsewhere, or {flag('serve')}")
    if save is not None:
        save = Path(save)
        if save.suffix.lower() != ".rrd":
            raise ConfigError(f"{command}: {flag('save')} expects a .rrd file name, got {str(save)!r}")
        if save.is_dir():
            raise ConfigError(f"{command}: {flag('save')} {save} is a directory")
    if connect is not None:
        connect = connect_url(connect, command=command, flag=flag)
        if spawn and connect == DEFAULT_CONNECT_URL:
            raise ConfigError(f"{command}: {flag('spawn')} already streams to the spawned viewer at "
                              f"{DEFAULT_CONNECT_URL}; give {flag('connect')} another viewer's address "
                              "or drop one of them")
        if probe:
            _check_reachable(connect, command, flag)
    return Sinks(save, bool(spawn), connect, bool(serve))


def _free_port(preferred: int) -> int:
    """``preferred`` if nothing listens on it here, else a free port chosen by the system."""
    for port in (preferred, 0):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise ConfigError("--serve: no free port for the gRPC server")


@dataclasses.dataclass
class Stream:
    """An open recording (:func:`recording`): the rerun RecordingStream, its sinks, and where a
    served recording can be watched (``served``: {"grpc": rerun URL, "web": browser URL or None};
    None without ``serve``)."""

    rec: object
    sinks: Sinks
    served: dict | None = None


def open_stream(save=None, spawn: bool = False, application_id: str = "mjx_imitation", *,
                connect: str | None = None, serve: bool = False, sinks: Sinks | None = None,
                command: str = "view") -> Stream:
    """A new rerun stream to every sink at once (``sinks``, or the others checked by
    :func:`check_sinks`). rerun writes ``save`` as it logs (:func:`recording` writes a temporary
    beside its output instead). ``serve`` hosts rerun's gRPC server (port 9876, or a free one)
    and a web viewer (port 9090, or a free one) that connects to it, both up until the stream is
    closed. Raises ConfigError for sinks that cannot be opened."""
    from mjx_imitation.viz.log import _rr

    rr = _rr()
    if sinks is None:
        sinks = check_sinks(save, spawn, connect, serve, command=command)
    if sinks.save is not None:
        sinks.save.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    out, served = [], None
    if sinks.spawn:
        try:
            rec.spawn(connect=False)
        except Exception as err:  # no viewer executable, port in use, ...
            raise ConfigError(f"{command}: could not spawn the rerun viewer: {err}") from None
        out.append(rr.GrpcSink())
    if sinks.connect is not None:
        out.append(rr.GrpcSink(sinks.connect))
    if sinks.serve:
        # rerun 0.46 renamed GrpcServerSink to RelayServerSink (the old name warns)
        server_sink = getattr(rr, "RelayServerSink", None) or getattr(rr, "GrpcServerSink", None)
        if server_sink is None:
            raise ConfigError(f"{command}: serving needs rerun-sdk >= 0.26 (rr.GrpcServerSink); "
                              "pip install -U rerun-sdk")
        port = _free_port(DEFAULT_GRPC_PORT)
        out.append(server_sink(port=port))
        grpc_url = f"rerun+http://127.0.0.1:{port}/proxy"
        served = {"grpc": grpc_url, "web": None}
        web_port = _free_port(DEFAULT_WEB_PORT)
        try:
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
            served["web"] = f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}"
        except Exception as err:  # a wheel without the web viewer's assets: gRPC only
            warnings.warn(InputWarning(f"no web viewer ({err}); connect a native one: "
                                       f"rerun --connect {grpc_url}"))
    if sinks.save is not None:
        out.append(rr.FileSink(str(sinks.save)))
    rec.set_sinks(*out)
    return Stream(rec, sinks, served)


def close_stream(rec) -> None:
    """Flush everything logged and close the stream's sinks (the .rrd is complete after this). A
    viewer that went away is a warning, not an error: the other sinks are complete."""
    if isinstance(rec, Stream):
        rec = rec.rec
    try:
        rec.flush()
    except RuntimeError as err:  # a gRPC viewer that could not be reached (rerun retries ~6 s)
        warnings.warn(InputWarning(f"rerun: {err}"))
    rec.disconnect()


@contextlib.contextmanager
def recording(sinks: Sinks, application_id: str = "mjx_imitation", *,
              keep_on_interrupt: bool = False) -> Iterator[Stream]:
    """An open :class:`Stream` to ``sinks``, closed on exit; its .rrd written whole or not at all.

    rerun writes into a temporary ``.<stem>.<pid>.partial.rrd`` beside ``sinks.save``, renamed to
    it once the stream is closed. On an error the temporary is removed (no partial recording under
    the asked name); on KeyboardInterrupt (Ctrl-C, and SIGTERM where it raises one) too, unless
    ``keep_on_interrupt``: then the stream is closed as on success (rerun writes the footer) and
    what was logged up to the interrupt becomes the .rrd (``train --rerun``).
    """
    final = sinks.save
    partial = None if final is None else final.with_name(f".{final.stem}.{os.getpid()}.partial.rrd")
    try:
        stream = open_stream(sinks=dataclasses.replace(sinks, save=partial),
                             application_id=application_id)
    except BaseException:
        if partial is not None:
            partial.unlink(missing_ok=True)
        raise
    stream.sinks = sinks
    keep = False
    try:
        try:
            yield stream
            keep = True
        except KeyboardInterrupt:
            keep = keep_on_interrupt
            raise
        finally:
            close_stream(stream.rec)
            if partial is not None and keep:
                os.replace(partial, final)  # the recording is complete: under its name at last
    finally:
        if partial is not None and not keep:
            partial.unlink(missing_ok=True)


def serving_line(served: dict, what: str = "the recording") -> str:
    """``serving the recording at rerun+http://...; watch it with `rerun --connect URL` or in a
    browser at http://...`` (one line)."""
    line = f"serving {what} at {served['grpc']}: watch it with `rerun --connect {served['grpc']}`"
    if served.get("web"):
        line += f" or in a browser at {served['web']}"
    return line
