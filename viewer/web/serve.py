"""A static HTTP server of one folder on 127.0.0.1, on a free port, in a daemon thread: what
`vismap view --web` opens, and what the tests and the benchmark load the page from (a page's
fetch() of its blobs needs http://, not file://)."""

from __future__ import annotations

import functools
import http.server
import threading
import time


class _Quiet(http.server.SimpleHTTPRequestHandler):
    """The standard handler without a log line per request, and with .js and .bin typed; each
    request's path and arrival (time.perf_counter) go to the server's `requests` (the benchmark's clock)."""

    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".bin": "application/octet-stream",
                      ".json": "application/json"}

    def log_message(self, format, *args):   # noqa: A002 (the base class's name)
        pass

    def parse_request(self) -> bool:
        ok = super().parse_request()
        if ok:
            self.server.requests.append((self.path, time.perf_counter()))
        return ok


class SiteServer:
    """Serve `folder` at `url` until `close()` (also a context manager)."""

    def __init__(self, folder, port: int = 0):
        handler = functools.partial(_Quiet, directory=str(folder))
        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
        self.httpd.daemon_threads = True
        self.httpd.requests = []
        self.requests = self.httpd.requests
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    def __enter__(self) -> "SiteServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
