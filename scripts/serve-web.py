#!/usr/bin/env python3
"""Static server for web/dist that serves the pre-compressed files scripts/build-web.sh writes.

For a request of FILE it sends FILE.br (Content-Encoding: br) when the client accepts brotli,
else FILE.gz (gzip) when it accepts gzip, else FILE; always with FILE's Content-Type (wasm as
application/wasm, so the browser can compile it while it downloads) and Vary: Accept-Encoding.

Usage: scripts/serve-web.py [--dir web/dist] [--port 8080] [--host 127.0.0.1]
With --port 0 it picks a free port; the first line it prints is `serving http://HOST:PORT/`.
"""

import argparse
import http.server
import mimetypes
import os
import re
import sys

TYPES = {
    ".wasm": "application/wasm",
    ".js": "text/javascript",
    ".html": "text/html; charset=utf-8",
    ".svg": "image/svg+xml",
    ".json": "application/json",
    ".ico": "image/x-icon",
}

HASHED = re.compile(r"\.[0-9a-f]{16}\.")


class Handler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, fmt, *args):  # quiet: the test prints what matters
        if os.environ.get("LILAC_SERVE_LOG"):
            super().log_message(fmt, *args)

    def send_head(self):
        path = self.translate_path(self.path)
        if os.path.isdir(path):
            path = os.path.join(path, "index.html")
        if not os.path.isfile(path):
            self.send_error(404, "not found")
            return None
        accept = self.headers.get("Accept-Encoding", "")
        encodings = [e.split(";")[0].strip() for e in accept.split(",")]
        chosen, encoding = path, None
        for enc, ext in (("br", ".br"), ("gzip", ".gz")):
            if enc in encodings and os.path.isfile(path + ext):
                chosen, encoding = path + ext, enc
                break
        ext = os.path.splitext(path)[1]
        ctype = TYPES.get(ext) or mimetypes.guess_type(path)[0] or "application/octet-stream"
        f = open(chosen, "rb")
        size = os.fstat(f.fileno()).st_size
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(size))
        self.send_header("Vary", "Accept-Encoding")
        # index.html must be revalidated; a file named by its content hash (models/NAME.HASH.planes,
        # scripts/byte-planes.py) never changes; the rest may be cached for a day.
        if ext == ".html":
            cache = "no-cache"
        elif HASHED.search(os.path.basename(path)):
            cache = "public, max-age=31536000, immutable"
        else:
            cache = "public, max-age=86400"
        self.send_header("Cache-Control", cache)
        if encoding:
            self.send_header("Content-Encoding", encoding)
        self.end_headers()
        return f


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default="web/dist")
    ap.add_argument("--port", type=int, default=8080)
    ap.add_argument("--host", default="127.0.0.1")
    a = ap.parse_args()
    if not os.path.isfile(os.path.join(a.dir, "index.html")):
        sys.exit(f"{a.dir}/index.html is missing: build it with scripts/build-web.sh")
    handler = lambda *args, **kw: Handler(*args, directory=a.dir, **kw)  # noqa: E731
    server = http.server.ThreadingHTTPServer((a.host, a.port), handler)
    print(f"serving http://{a.host}:{server.server_address[1]}/", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
