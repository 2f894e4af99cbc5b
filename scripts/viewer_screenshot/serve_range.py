"""A static file server that answers HTTP Range requests, for the viewer's remote-file
data source (it reads a bag by byte ranges and refuses a server without them).

    python3 serve_range.py DIR PORT

Serves DIR on 127.0.0.1:PORT. Python's http.server ignores Range; this answers one range
(``bytes=a-b``, ``bytes=a-``, ``bytes=-n``) with 206, an unsatisfiable one with 416, and
anything else (no range, several ranges, a malformed or inverted one, which RFC 9110
says to ignore) with the whole file. Every reply advertises ``Accept-Ranges: bytes``.
"""

from __future__ import annotations

import http.server
import os
import re
import sys
from typing import IO, Any

_RANGE = re.compile(r'bytes=(\d*)-(\d*)$')


class RangeHandler(http.server.SimpleHTTPRequestHandler):
    """SimpleHTTPRequestHandler plus a single byte range per request."""

    _left: int | None = None     # bytes of the open range still to send; None: whole file

    def send_head(self) -> Any:
        """Headers for GET and HEAD; returns the file positioned at the range's start
        (the base class then copies it with :meth:`copyfile`), or None after an error
        reply."""
        self._left = None
        path = self.translate_path(self.path)
        match = _RANGE.match(self.headers.get('Range', ''))
        if match is None or not os.path.isfile(path) or match.groups() == ('', ''):
            return super().send_head()
        size = os.path.getsize(path)
        first, last = match.groups()
        if first and last and int(last) < int(first):
            return super().send_head()           # inverted: ignored, the whole file
        start = int(first) if first else max(size - int(last), 0)
        end = min(int(last), size - 1) if first and last else size - 1
        if start > end:                          # past the end, or bytes=-0
            self.send_response(416, 'range not satisfiable')
            self.send_header('Content-Range', f'bytes */{size}')
            self.send_header('Content-Length', '0')
            self.end_headers()
            return None
        f = open(path, 'rb')
        try:
            f.seek(start)
            self.send_response(206)
            self.send_header('Content-Type', self.guess_type(path))
            self.send_header('Content-Range', f'bytes {start}-{end}/{size}')
            self.send_header('Content-Length', str(end - start + 1))
            self.end_headers()
        except BaseException:
            f.close()
            raise
        self._left = end - start + 1
        return f

    def copyfile(self, source: IO[bytes], outputfile: IO[bytes]) -> None:  # type: ignore[override]
        """Copy the open range (or the whole file); the viewer cancels reads it no
        longer needs, so a reset connection ends the copy quietly."""
        try:
            if self._left is None:
                super().copyfile(source, outputfile)
                return
            left = self._left
            while left > 0:
                chunk = source.read(min(1 << 16, left))
                if not chunk:
                    break
                outputfile.write(chunk)
                left -= len(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass

    def end_headers(self) -> None:
        """The range and CORS headers the viewer checks before it reads by range."""
        self.send_header('Accept-Ranges', 'bytes')
        self.send_header('Access-Control-Allow-Origin', '*')
        self.send_header('Access-Control-Allow-Headers', 'Range')
        self.send_header('Access-Control-Expose-Headers',
                         'Accept-Ranges, Content-Length, Content-Range')
        super().end_headers()

    def log_message(self, *args: Any) -> None:
        """Quiet: the viewer makes hundreds of range reads per bag."""


def main(argv: list[str]) -> int:
    """Serve ``argv[0]`` on 127.0.0.1, port ``argv[1]``, until killed."""
    if len(argv) != 2:
        raise SystemExit(__doc__)
    os.chdir(argv[0])
    http.server.ThreadingHTTPServer(('127.0.0.1', int(argv[1])), RangeHandler).serve_forever()
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
