"""The live page's HTTP routes and WebSocket under hostile requests, on loopback only, in bounded loops.

A :class:`live.web.LiveServer` runs in a child process under the harness's
address-space cap, publishing frames. The test talks to it over raw sockets on
127.0.0.1: requests with another ``Host`` (DNS rebinding), another
``Origin``, no token or a wrong one are refused with 403 and never see a
frame; the page's own requests are served; a bounded series of malformed
requests leaves the server up and its log at one line per
:data:`live.web.LOG_INTERVAL_S` at most, without a traceback.
"""

from __future__ import annotations

import json
import socket
import time

import pytest

pytest.importorskip("aiohttp", reason="aiohttp is not installed (pip install .[live])")

_SERVER = r"""
import json, sys, threading, time
from live.web import LiveServer
srv = LiveServer("127.0.0.1", 0, setup={"bones": [[0, 1]]}, metrics=lambda: {"fps": 12.5, "room": "SECRET-METRICS"},
                 log=lambda line: print("LOG " + line, file=sys.stderr, flush=True)).start()
print(json.dumps({"port": srv.port, "token": srv.token}), flush=True)
done = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
k = 0
t_end = time.monotonic() + 240
while not done.is_set() and time.monotonic() < t_end:
    srv.publish({"frame": k, "joints": [[0.1, 2.0, 1.0]], "room": "SECRET-FRAME"})
    k += 1
    time.sleep(0.02)
srv.stop()
print(json.dumps({"refused": srv.refused, "sent": srv.sent}), flush=True)
"""

_WS_KEY = "dGhlIHNhbXBsZSBub25jZQ=="
#: Most bytes read back from one request.
_READ_CAP = 1 << 16


def _complete(got: bytes, want: bytes | None) -> bool:
    """A whole HTTP response (headers and Content-Length body) is in ``got``, and ``want`` too when given."""
    head, sep, body = got.partition(b"\r\n\r\n")
    if not sep:
        return False
    if want is not None:
        return want in got
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length" and value.strip().isdigit():
            return len(body) >= int(value)
    return False


def _exchange(port: int, raw: bytes, *, read_s: float = 3.0, half_close: bool = False, want=None) -> bytes:
    """Send ``raw`` to 127.0.0.1:port and read the reply (until it is complete, the connection closes, the cap
    or ``read_s``); ``want``: bytes to wait for after the headers (a WebSocket's first messages)."""
    with socket.create_connection(("127.0.0.1", port), timeout=read_s) as s:
        try:
            s.sendall(raw)
            if half_close:
                s.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        got = b""
        t_end = time.monotonic() + read_s
        while len(got) < _READ_CAP and time.monotonic() < t_end:
            try:
                block = s.recv(4096)
            except (socket.timeout, OSError):
                break
            if not block:
                break
            got += block
            if _complete(got, want):
                break
        return got


def _get(port, path, *, host=None, origin=None, extra=""):
    lines = [f"GET {path} HTTP/1.1", f"Host: {host if host is not None else f'127.0.0.1:{port}'}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    lines.append("Connection: close")
    return ("\r\n".join(lines) + "\r\n" + extra + "\r\n").encode("latin-1")


def _upgrade(port, path, *, host=None, origin=None):
    extra = (f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {_WS_KEY}\r\n"
             "Sec-WebSocket-Version: 13\r\n")
    lines = [f"GET {path} HTTP/1.1", f"Host: {host if host is not None else f'127.0.0.1:{port}'}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    return ("\r\n".join(lines) + "\r\n" + extra + "\r\n").encode("latin-1")


def _status(reply: bytes) -> int | None:
    head = reply.split(b"\r\n", 1)[0].split()
    return int(head[1]) if len(head) >= 2 and head[1].isdigit() else None


@pytest.fixture
def live_server(spawn_python):
    proc = spawn_python(_SERVER)
    line = proc.stdout.readline()
    if not line:
        pytest.fail("the live server did not start: " + proc.stderr.read().decode()[-2000:])
    info = json.loads(line)
    yield proc, info["port"], info["token"]


def _finish(proc):
    out, err = proc.communicate(b"", timeout=30)  # end of its stdin: it stops
    return json.loads(out.decode().strip().splitlines()[-1]), err.decode()


def _refusals(port, token):
    """(name, request bytes): every one must get 403 and no data."""
    own = f"http://127.0.0.1:{port}"
    t = f"?token={token}"
    return [
        ("ws_evil_origin", _upgrade(port, "/ws" + t, origin="http://evil.example")),
        ("ws_null_origin", _upgrade(port, "/ws" + t, origin="null")),
        ("ws_origin_other_port", _upgrade(port, "/ws" + t, origin=f"http://127.0.0.1:{port + 1}")),
        ("ws_origin_https", _upgrade(port, "/ws" + t, origin=f"https://127.0.0.1:{port}")),
        ("ws_rebound_host", _upgrade(port, "/ws" + t, host=f"evil.example:{port}", origin=f"http://evil.example:{port}")),
        ("ws_no_token", _upgrade(port, "/ws", origin=own)),
        ("ws_wrong_token", _upgrade(port, "/ws?token=" + "A" * len(token), origin=own)),
        ("ws_empty_token", _upgrade(port, "/ws?token=", origin=own)),
        ("ws_token_prefix", _upgrade(port, "/ws?token=" + token[:-1], origin=own)),
        ("ws_no_host", _upgrade(port, "/ws" + t, host="", origin=own)),
        ("metrics_rebound_host", _get(port, "/metrics" + t, host=f"evil.example:{port}")),
        ("metrics_host_no_port", _get(port, "/metrics" + t, host="127.0.0.1")),
        ("metrics_host_localhost", _get(port, "/metrics" + t, host=f"localhost:{port}")),
        ("metrics_no_token", _get(port, "/metrics")),
        ("metrics_wrong_token", _get(port, "/metrics?token=x")),
        ("metrics_evil_origin", _get(port, "/metrics" + t, origin="http://evil.example")),
        ("page_rebound_host", _get(port, "/", host="evil.example")),
        ("script_rebound_host", _get(port, "/live.js", host=f"attacker.test:{port}")),
        ("page_evil_origin", _get(port, "/", origin="http://evil.example")),
    ]


def _malformed(port, rng, n_random):
    """Bytes that are not good HTTP: each must end in a 4xx or a closed connection, one log line at most."""
    host = f"127.0.0.1:{port}".encode()
    fixed = [
        b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + bytes(64),  # a TLS hello
        b"GET / HTTP/1.1\r\nHost: " + host + b"\r\n" + b"X-Long: " + b"a" * 20000 + b"\r\n\r\n",
        b"GET /" + b"b" * 10000 + b" HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",
        b"GET / HTTP/9.9\r\nHost: " + host + b"\r\n\r\n",
        b"G\x00T / HTTP/1.1\r\nHost: " + host + b"\r\n\r\n",
        b"POST /metrics HTTP/1.1\r\nHost: " + host + b"\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n",
        b"POST / HTTP/1.1\r\nHost: " + host + b"\r\nContent-Length: -5\r\n\r\n",
        b"POST / HTTP/1.1\r\nHost: " + host + b"\r\nContent-Length: 99999999999\r\n\r\nabc",
        b"GET / HTTP/1.1\r\nHost: " + host + b"\r\n" + b"".join(b"H%d: v\r\n" % i for i in range(500)) + b"\r\n",
        b"GET / HTTP/1.1\r\nHost: " + host + b"\r\nbad header line\r\n\r\n",
        b"GET /ws HTTP/1.1\r\nHost: " + host + b"\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        b"Sec-WebSocket-Version: 99\r\n\r\n",
        b"\r\n\r\n\r\n",
        b"GET",
    ]
    randoms = [bytes(rng.integers(0, 256, int(rng.integers(1, 600)), dtype="uint8")) for _ in range(n_random)]
    return fixed + randoms


@pytest.mark.timeout(300)
def test_only_the_page_itself_may_watch(live_server):
    proc, port, token = live_server
    own = f"http://127.0.0.1:{port}"
    cases = _refusals(port, token)
    for name, raw in cases:
        reply = _exchange(port, raw)
        assert _status(reply) == 403, (name, reply[:300])
        assert b"SECRET" not in reply and b'"frame"' not in reply, (name, reply[:300])
    # the page's own requests are served
    assert _status(_exchange(port, _get(port, "/?token=" + token))) == 200
    assert _status(_exchange(port, _get(port, "/live.js"))) == 200
    metrics = _exchange(port, _get(port, "/metrics?token=" + token, origin=own))
    assert _status(metrics) == 200 and b"SECRET-METRICS" in metrics
    ws = _exchange(port, _upgrade(port, "/ws?token=" + token, origin=own), read_s=5.0, want=b"SECRET-FRAME")
    assert _status(ws) == 101 and b'"setup"' in ws and b"SECRET-FRAME" in ws, ws[:300]
    ws = _exchange(port, _upgrade(port, "/ws?token=" + token), read_s=5.0, want=b'"setup"')  # no Origin: no page
    assert _status(ws) == 101, ws[:300]
    stats, err = _finish(proc)
    assert stats["refused"] == len(cases), (stats, err[-3000:])
    assert "Traceback" not in err, err[-3000:]
    print(f"{len(cases)} refused requests")


@pytest.mark.timeout(300)
def test_malformed_requests_log_one_rate_limited_line(live_server, fuzz_rng, fuzz_cases):
    proc, port, token = live_server
    bad = _malformed(port, fuzz_rng, 6 * fuzz_cases)
    t0 = time.monotonic()
    for raw in bad:
        reply = _exchange(port, raw, read_s=1.5)  # a request cut short gets no answer: read_s bounds the wait
        status = _status(reply)
        assert status is None or 400 <= status < 500, (raw[:80], reply[:300])
        assert b"SECRET" not in reply, (raw[:80], reply[:300])
    elapsed = time.monotonic() - t0
    assert _status(_exchange(port, _get(port, "/metrics?token=" + token))) == 200  # still serving
    stats, err = _finish(proc)
    logged = [ln for ln in err.splitlines() if ln.startswith("LOG ")]
    assert "Traceback" not in err, err[-3000:]
    assert all(len(ln) < 500 for ln in logged), logged
    assert len(err.splitlines()) == len(logged), err[-3000:]  # nothing but the one-line log
    assert len(logged) <= elapsed + 2, (len(logged), elapsed, logged[:5])
    print(f"{len(bad)} malformed requests in {elapsed:.1f} s: {len(logged)} log lines")
