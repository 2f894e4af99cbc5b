"""A static file server that answers HTTP Range requests, for the viewer's remote-file
data source (it reads a bag by byte ranges and refuses a server without them).

    python3 serve_range.py DIR PORT

Serves DIR on 127.0.0.1:PORT. Python's http.server ignores Range; this answers
``bytes=a-b``, ``bytes=a-`` and ``bytes=-n`` with 206 and advertises
``Accept-Ranges: bytes`` on every reply.
"""

from __future__ import annotations

import http.server
import os
import re
import sys
from typing import IO, Any

_RANGE = re.compile(r'bytes=(\d*)-(\d*)$')


class RangeHandler(http.server.SimpleHTTPRequestHandler):
    """SimpleHTTPRequestHandler plus single byte ranges."""

    _left: int | None = None

    def send_head(self) -> Any:
        path = self.translate_path(self.path)
        match = _RANGE.match(self.headers.get('Range', ''))
        if match is None or not os.path.isfile(path) or match.groups() == ('', ''):
            self._left = None
            return super().send_head()
        size = os.path.getsize(path)
        first, last = match.groups()
        start = int(first) if first else max(size - int(last), 0)
        end = min(int(last), size - 1) if first and last else size - 1
        if start > end:
            self.send_error(416, 'range not satisfiable')
            return None
        f = open(path, 'rb')
        f.seek(start)
        self.send_response(206)
        self.send_header('Content-Type', self.guess_type(path))
        self.send_header('Content-Range', f'bytes {start}-{end}/{size}')
        self.send_header('Content-Length', str(end - start + 1))
        self.end_headers()
        self._left = end - start + 1
        return f

    def copyfile(self, source: IO[bytes], outputfile: IO[bytes]) -> None:  # type: ignore[override]
        # the viewer cancels the reads it no longer needs: a reset is not an error here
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
        self.send_header('Accept-Ranges', 'bytes')
        self.send_header('Access-Control-Allow-Origin', '*')
        self.send_header('Access-Control-Allow-Headers', 'Range')
        self.send_header('Access-Control-Expose-Headers',
                         'Accept-Ranges, Content-Length, Content-Range')
        super().end_headers()

    def log_message(self, *args: Any) -> None:
        pass


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        raise SystemExit(__doc__)
    os.chdir(argv[0])
    http.server.ThreadingHTTPServer(('127.0.0.1', int(argv[1])), RangeHandler).serve_forever()
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
