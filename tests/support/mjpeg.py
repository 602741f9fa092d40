"""An MJPEG stream over HTTP on 127.0.0.1 (what IP cameras and phone webcam apps serve), fed from frames."""

from __future__ import annotations

import http.server
import socketserver
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import cv2
import numpy as np


@contextmanager
def mjpeg_stream(frames: Sequence[np.ndarray], fps: float = 20.0, count: int | None = None) -> Iterator[str]:
    """Serve ``count`` frames (cycling through ``frames``; default: each once) at ``fps`` to every client;
    yields the stream's URL. The server stops at the end of the block."""
    jpegs = [cv2.imencode(".jpg", f)[1].tobytes() for f in frames]
    total = len(jpegs) if count is None else count

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
            self.end_headers()
            try:
                for i in range(total):
                    jpg = jpegs[i % len(jpegs)]
                    self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                     + str(len(jpg)).encode() + b"\r\n\r\n" + jpg + b"\r\n")
                    time.sleep(1.0 / fps)
            except (BrokenPipeError, ConnectionResetError):
                pass

        def log_message(self, *args) -> None:
            pass

    server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/stream.mjpg"
    finally:
        server.shutdown()
        server.server_close()

