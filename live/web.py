"""The live page: one HTML page, its script, and a WebSocket of frames, served by aiohttp.

The server runs its own asyncio loop in a thread. :meth:`LiveServer.publish`
(called from the pipeline's threads) replaces the latest frame; each
connected page gets the newest frame when it is ready for one, so a slow
browser skips frames instead of making anything queue up.

Routes: ``/`` the page, ``/live.js`` its script, ``/ws`` the WebSocket
(JSON messages: ``{"type": "setup", ...}`` once, then ``{"type": "frame",
...}``), ``/metrics`` the current metrics as JSON. Nothing is loaded from
elsewhere.

Who may watch
-------------
The stream shows the people in a room, so the server answers only the page
it served:

- every route refuses (403) a ``Host`` header other than the served
  ``host:port`` (DNS rebinding: a page of another site that resolves its own
  name to this address sends its own name as ``Host``);
- every route refuses an ``Origin`` header other than the served origin
  ``http://host:port`` (a WebSocket is not bound by the same-origin rule: any
  page open in the browser could otherwise connect to it);
- ``/ws`` and ``/metrics`` need the run's token, ``?token=...``: a random
  string made at start and printed in the page's URL (:attr:`LiveServer.url`);
  the page passes it on to its WebSocket (a client that is not a browser
  page sends no ``Origin``: the token and ``Host`` are what it needs);
- ``allow_origins`` (``fmcw live --allow-origin``) adds origins deliberately,
  and their ``host:port`` as a ``Host`` (e.g. the machine's address when
  serving on ``0.0.0.0``).

A malformed or refused request is logged as one line (rate-limited: at most
one line per :data:`LOG_INTERVAL_S`, with a count of the lines left out),
never as a traceback.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import re
import secrets
import sys
import threading
import time
from pathlib import Path

from fmcw.errors import HardwareError, ParameterError

__all__ = ["LiveServer", "LOG_INTERVAL_S", "check_origin"]

_STATIC = Path(__file__).with_name("static")
#: Shortest time between two log lines about bad requests (the others are counted).
LOG_INTERVAL_S = 1.0
#: Routes that carry the room's data: the token is required there.
_DATA_ROUTES = ("/ws", "/metrics")
_ORIGIN = re.compile(r"(https?)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+)(?::([0-9]{1,5}))?")


def check_origin(origin: str) -> str:
    """``origin`` if it is ``http(s)://host[:port]`` (no path, no wildcard), else a ParameterError.

    Examples
    --------
    >>> check_origin("http://192.168.1.5:8765")
    'http://192.168.1.5:8765'
    >>> check_origin("*")
    Traceback (most recent call last):
    ...
    fmcw.errors.ParameterError: --allow-origin '*' is not an origin such as http://192.168.1.5:8765 (scheme, host and port; no path, no wildcard)
    """
    m = _ORIGIN.fullmatch(origin) if isinstance(origin, str) else None
    if m is None or (m.group(3) is not None and not 0 < int(m.group(3)) <= 65535):
        from fmcw.untrusted import excerpt

        raise ParameterError(f"--allow-origin {excerpt(origin)} is not an origin such as http://192.168.1.5:8765 "
                             "(scheme, host and port; no path, no wildcard)")
    return origin


def _origin_netloc(origin: str) -> str:
    m = _ORIGIN.fullmatch(origin)
    port = m.group(3) or ("443" if m.group(1) == "https" else "80")
    return f"{m.group(2).lower()}:{port}"


class _OneLineLog(logging.Handler):
    """aiohttp's server log as one line per record, rate-limited, without tracebacks."""

    def __init__(self, server):
        super().__init__(logging.DEBUG)
        self.server = server

    def emit(self, record):
        try:
            text = record.getMessage()
        except (TypeError, ValueError):
            text = str(record.msg)
        exc = record.exc_info[1] if record.exc_info else None
        if exc is not None:  # aiohttp's parser errors quote the request: a short escaped excerpt only
            detail = " ".join(str(exc).split())
            text = f"{text}: {type(exc).__name__}: {ascii(detail[:120])[1:-1]}{'...' if len(detail) > 120 else ''}"
        self.server._note(text)


class LiveServer:
    """Serve the page on ``host:port`` (port 0 picks a free one, see :attr:`url`).

    Parameters
    ----------
    host, port : str, int
    setup : dict, optional
        Sent once to each page (bones, radars, extent).
    metrics : callable, optional
        Returns the metrics that ``/metrics`` answers.
    token : str, optional
        The run's token (default: a fresh random one); :attr:`url` carries it.
    allow_origins : sequence of str, optional
        More origins (``http://host:port``) to accept, with their ``host:port`` as ``Host``.
    log : callable, optional
        Takes one line about a refused or malformed request (default: standard error).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, *, setup=None, metrics=None, token=None,
                 allow_origins=(), log=None):
        self.host, self.port = host, int(port)
        self.token = token if token is not None else secrets.token_urlsafe(18)
        self.allow_origins = tuple(check_origin(o) for o in allow_origins)
        self._log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self._last_note = -float("inf")
        self._notes_left_out = 0
        self.refused = 0
        self.setup = dict(setup or {})
        self._metrics = metrics or (lambda: {})
        self._latest = None
        self._seq = 0
        self._loop = None
        self._thread = None
        self._ready = threading.Event()
        self._error = None
        self._event = None
        self.clients = 0
        self.sent = 0

    @property
    def netloc(self) -> str:
        """``host:port`` served (IPv6 in brackets), as a browser sends it in ``Host``."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"

    @property
    def origin(self) -> str:
        """The page's origin, ``http://host:port``."""
        return f"http://{self.netloc}"

    @property
    def url(self) -> str:
        """The page's address with the run's token (the page passes it on to its WebSocket)."""
        return f"{self.origin}/?token={self.token}"

    # ------------------------------------------------------------- who may watch
    def _allowed_hosts(self) -> set:
        hosts = {self.netloc.lower()}
        if self.port == 80:
            hosts.add(self.netloc.lower().rsplit(":", 1)[0])
        for o in self.allow_origins:
            netloc = _origin_netloc(o)
            hosts.add(netloc)
            if netloc.endswith((":80", ":443")):
                hosts.add(netloc.rsplit(":", 1)[0])
        return hosts

    def refusal(self, headers, path: str, query) -> str | None:
        """Why a request with these ``headers``, ``path`` and ``query`` is refused, or None (see the module doc)."""
        from fmcw.untrusted import excerpt

        host = headers.get("Host")
        if host is None or host.lower() not in self._allowed_hosts():
            return f"Host {excerpt(host)} is not this page's ({self.netloc})"
        origin = headers.get("Origin")
        if origin is not None and origin != self.origin and origin not in self.allow_origins:
            return f"Origin {excerpt(origin)} is not this page's ({self.origin}); see --allow-origin"
        if path in _DATA_ROUTES:
            token = query.get("token")
            if not isinstance(token, str) or not hmac.compare_digest(token.encode("utf-8", "replace"),
                                                                     self.token.encode()):
                return "no token, or not this run's: open the URL that fmcw live printed"
        return None

    def _note(self, line: str) -> None:
        """Log one line about a bad request, at most one per LOG_INTERVAL_S (the others counted)."""
        now = time.monotonic()
        if now - self._last_note < LOG_INTERVAL_S:
            self._notes_left_out += 1
            return
        more = f" ({self._notes_left_out} more left out)" if self._notes_left_out else ""
        self._last_note, self._notes_left_out = now, 0
        self._log(f"live: {' '.join(line.split())[:300]}{more}")

    def _guard(self):
        from aiohttp import web

        @web.middleware
        async def guard(request, handler):
            from fmcw.untrusted import excerpt

            problem = self.refusal(request.headers, request.path, request.query)
            if problem is not None:
                self.refused += 1
                self._note(f"refused {request.method} {excerpt(request.path, 60)} from {request.remote}: {problem}")
                raise web.HTTPForbidden(text=problem + "\n")
            return await handler(request)

        return guard

    def start(self) -> "LiveServer":
        self._thread = threading.Thread(target=self._serve, name="live-web", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise HardwareError(f"cannot serve the live page on {self.host}:{self.port}: {self._error}")
        return self

    def _serve(self):
        from aiohttp import web

        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        self._event = asyncio.Event()
        app = web.Application(middlewares=[self._guard()], client_max_size=1 << 16)
        app.router.add_get("/", self._page)
        app.router.add_get("/live.js", self._script)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/metrics", self._metrics_route)
        server_log = logging.getLogger(f"live.web.{id(self)}")
        server_log.propagate = False
        server_log.handlers[:] = [_OneLineLog(self)]
        server_log.setLevel(logging.INFO)  # BadHttpMethod from a port scan is DEBUG: not logged
        runner = web.AppRunner(app, access_log=None, logger=server_log)
        try:
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port)
            loop.run_until_complete(site.start())
            self.port = runner.addresses[0][1]
        except OSError as exc:
            self._error = str(exc)
            self._ready.set()
            return
        self._ready.set()
        self._stop_future = loop.create_future()
        loop.run_until_complete(self._stop_future)
        loop.run_until_complete(runner.cleanup())
        pending = [t for t in asyncio.all_tasks(loop) if not t.done()]  # connections still open: closed quietly
        for task in pending:
            task.cancel()
        if pending:
            loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
        loop.close()

    async def _page(self, request):
        from aiohttp import web

        return web.FileResponse(_STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _script(self, request):
        from aiohttp import web

        return web.FileResponse(_STATIC / "live.js", headers={"Cache-Control": "no-store",
                                                              "Content-Type": "text/javascript"})

    async def _metrics_route(self, request):
        from aiohttp import web

        return web.json_response(self._metrics(), dumps=lambda o: json.dumps(o, default=float))

    async def _ws(self, request):
        from aiohttp import WSMsgType, web

        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=1 << 16)
        await ws.prepare(request)
        self.clients += 1
        try:
            await ws.send_str(json.dumps({"type": "setup", **self.setup}))
            seen = -1
            while not ws.closed:
                if self._seq == seen:
                    self._event.clear()
                    try:
                        await asyncio.wait_for(self._event.wait(), 1.0)
                    except asyncio.TimeoutError:
                        pass
                    continue
                seen = self._seq
                msg = self._latest
                if msg is not None:
                    await ws.send_str(msg)
                    self.sent += 1
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            self.clients -= 1
        return ws

    def publish(self, message: dict) -> None:
        """Make ``message`` the latest frame (thread-safe; older unsent frames are skipped)."""
        text = json.dumps({"type": "frame", **message}, separators=(",", ":"), default=float)
        loop = self._loop
        if loop is None or loop.is_closed():
            return

        def update():
            self._latest = text
            self._seq += 1
            self._event.set()

        try:
            loop.call_soon_threadsafe(update)
        except RuntimeError:  # the loop closed meanwhile
            pass

    def stop(self) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed() and hasattr(self, "_stop_future"):
            loop.call_soon_threadsafe(lambda: self._stop_future.done() or self._stop_future.set_result(None))
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
