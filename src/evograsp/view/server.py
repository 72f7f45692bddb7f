"""A small threaded HTTP server (standard library) for the viewer page and the labelling app's JSON API.

Requests are routed by (method, path). Errors are JSON ``{"error": "..."}`` with a 4xx status; a POST
must carry ``Content-Type: application/json`` (so another site open in the same browser cannot post to
it without a CORS preflight, which this server never grants) and a body of at most 64 KiB. Every
request must name this server in its Host (the bound address, an IP literal or localhost: a
DNS-rebinding page's own domain is refused) and, if it carries an Origin, come from this server's own
page; both are refused with 403. Malformed requests (bad JSON, JSON nested too deeply, ids out of
range) are 400s.
"""

from __future__ import annotations

import ipaddress
import json
import math
import socket
import sys
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

MAX_BODY = 64 * 1024
#: ids are SQLite integers: anything outside this range names nothing and must not reach the store
MAX_ID = 2**63 - 1
LOOPBACK_NAMES = ("localhost", "localhost.")


def _host_name(host_header: str) -> tuple[str, int | None] | None:
    """(hostname, port) of a Host header or an origin's authority; None if it is malformed."""
    try:
        parts = urlsplit(f"//{host_header}")
        return (parts.hostname or "").lower(), parts.port
    except ValueError:
        return None


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


def allowed_host(host_header: str | None, bound: str, port: int) -> bool:
    """Whether a request's Host names this server: its port, and the bound address, an IP literal or
    localhost. A DNS-rebinding page reaches the server under its own domain name, so a name other
    than localhost is refused (when bound to every interface, this machine's own names are accepted too)."""
    if not host_header:
        return False
    found = _host_name(host_header)
    if found is None:
        return False
    name, got_port = found
    if (got_port or 80) != port or not name:
        return False
    if name in LOOPBACK_NAMES or _is_ip(name) or name == bound.lower():
        return True
    if bound in ("0.0.0.0", "::", ""):
        return name in {socket.gethostname().lower(), socket.getfqdn().lower()}
    return False


def same_origin(origin: str | None, host_header: str | None) -> bool:
    """Whether an Origin header (absent for non-browser clients) is the server's own: the page this
    server served, at the Host the request was sent to."""
    if origin is None:
        return True
    parts = urlsplit(origin)
    return parts.scheme == "http" and bool(host_header) and parts.netloc.lower() == host_header.lower()


class HttpError(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class Request:
    method: str
    path: str
    query: dict[str, str]
    body: dict | None

    def field(self, name: str, kind: type = int):
        """A required field of the JSON body (or of the query for a GET) of type ``kind``."""
        source = self.body if self.body is not None else self.query
        if name not in source:
            raise HttpError(400, f"missing field '{name}'")
        value = source[name]
        if kind is int and isinstance(value, str) and self.body is None:
            try:
                value = int(value)
            except ValueError:
                raise HttpError(400, f"field '{name}' must be an integer") from None
        if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
            raise HttpError(400, f"field '{name}' must be an integer")
        if kind is int and not -MAX_ID <= value <= MAX_ID:
            raise HttpError(400, f"field '{name}' is out of range")
        if kind is str and not isinstance(value, str):
            raise HttpError(400, f"field '{name}' must be a string")
        return value


@dataclass
class Response:
    status: int
    body: bytes
    content_type: str

    @staticmethod
    def json(data, status: int = 200) -> Response:
        return Response(status, json.dumps(_finite(data), allow_nan=False).encode(), "application/json")

    @staticmethod
    def html(text: str) -> Response:
        return Response(200, text.encode(), "text/html; charset=utf-8")


Handler = Callable[[Request], Response]


def _finite(data):
    """NaN and infinities have no JSON spelling: they become null."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: _finite(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [_finite(v) for v in data]
    return data


def _handler_class(routes: dict[tuple[str, str], Handler], errors: tuple[tuple[type, int], ...], quiet: bool):
    class RequestHandler(BaseHTTPRequestHandler):
        server_version = "evograsp"
        protocol_version = "HTTP/1.1"

        def log_message(self, fmt, *args):
            if not quiet:
                sys.stderr.write(f"{self.address_string()} {fmt % args}\n")

        def _send(self, resp: Response) -> None:
            self.send_response(resp.status)
            self.send_header("Content-Type", resp.content_type)
            self.send_header("Content-Length", str(len(resp.body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            self.wfile.write(resp.body)

        def _read_body(self) -> dict:
            if self.headers.get("Transfer-Encoding"):
                raise HttpError(411, "send the body with a Content-Length")
            try:
                length = int(self.headers.get("Content-Length", ""))
            except ValueError:
                raise HttpError(411, "a POST needs a Content-Length") from None
            if length < 0 or length > MAX_BODY:
                self.close_connection = True
                raise HttpError(413, f"request body over {MAX_BODY} bytes")
            raw = self.rfile.read(length)
            if self.headers.get_content_type() != "application/json":
                raise HttpError(415, "send JSON with Content-Type: application/json")
            try:
                body = json.loads(raw)
            except (UnicodeDecodeError, json.JSONDecodeError) as e:
                raise HttpError(400, f"malformed JSON: {e}") from None
            except RecursionError:
                raise HttpError(400, "malformed JSON: nested too deeply") from None
            if not isinstance(body, dict):
                raise HttpError(400, "the JSON body must be an object")
            return body

        def _dispatch(self, method: str) -> None:
            try:
                bound, port = self.server.server_address[:2]
                host = self.headers.get("Host")
                if not allowed_host(host, bound, port):
                    raise HttpError(403, "this server answers only requests addressed to it (Host)")
                if not same_origin(self.headers.get("Origin"), host):
                    raise HttpError(403, "cross-origin requests are refused (Origin)")
                url = urlsplit(self.path)
                route = routes.get((method, url.path))
                if route is None:
                    if any(p == url.path for _, p in routes):
                        raise HttpError(405, f"{method} is not allowed on {url.path}")
                    raise HttpError(404, f"no such page: {url.path}")
                query = {k: v[-1] for k, v in parse_qs(url.query).items()}
                body = self._read_body() if method == "POST" else None
                resp = route(Request(method, url.path, query, body))
            except HttpError as e:
                resp = Response.json({"error": e.message}, e.status)
            except Exception as e:  # the route's own user-facing errors, then anything else
                for kind, status in errors:
                    if isinstance(e, kind):
                        resp = Response.json({"error": str(e)}, status)
                        break
                else:
                    traceback.print_exc(file=sys.stderr)
                    resp = Response.json({"error": f"internal error: {type(e).__name__}: {e}"}, 500)
            self._send(resp)

        def do_GET(self):
            self._dispatch("GET")

        def do_POST(self):
            self._dispatch("POST")

        def do_PUT(self):
            self._dispatch("PUT")

        def do_DELETE(self):
            self._dispatch("DELETE")

    return RequestHandler


class WebServer:
    """Serve ``routes`` on ``host:port`` (port 0: any free port); ``errors`` maps exception types raised
    by routes to HTTP statuses (first match wins)."""

    def __init__(
        self,
        routes: dict[tuple[str, str], Handler],
        host: str = "127.0.0.1",
        port: int = 0,
        errors: tuple[tuple[type, int], ...] = (),
        quiet: bool = True,
    ):
        self.httpd = ThreadingHTTPServer((host, port), _handler_class(routes, errors, quiet))
        self.httpd.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{port}/"

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def serve_until_interrupted(self, open_browser: bool = False) -> None:
        """Serve in the foreground (optionally opening the page in a browser) until Ctrl-C."""
        if open_browser:
            import webbrowser

            webbrowser.open(self.url)
        try:
            self.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            self.httpd.server_close()

    def start(self) -> WebServer:
        """Serve from a background thread (tests, notebooks)."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join()


def page_routes(page: str) -> dict[tuple[str, str], Handler]:
    """Routes serving one HTML page at ``/``."""
    return {("GET", "/"): lambda req: Response.html(page)}
