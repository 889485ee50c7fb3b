"""Slow clients against isoslice-server's metrics port (issue 14, defect 5).

Usage: metrics_slow_clients.py PORT [--trickle N] [--seconds S] [--idle N2]

Phase 1: N connections (default 80) each send the start of a request,
"GET /metrics HTTP/1.1", a Host line, then one byte of a header line every
second (on a thread of its own), never finishing it. For S seconds
(default 12) a fresh client asks for GET /metrics and GET /healthz every
half second; each must be answered (200, the expected body) within 2 s. Every trickling connection must have
been closed by the server by the end (a request that has not arrived
within a few seconds is dropped), and none must have got a 200.
Phase 2: N2 connections (default 320, more than the server keeps open by
default) connect and send nothing; fresh clients must still be answered
within 2 s, and the server must have closed idle connections beyond its
cap at once (within 1 s of the last one opening).
Exits 1 with a FAIL line per failed check; prints "ok" lines otherwise.
"""
import argparse
import errno
import select
import socket
import sys
import threading
import time

failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def http_get(port, path, timeout):
    """(status, body, seconds) of one GET on a new connection, all within
    `timeout` seconds in total; status None on a timeout or error."""
    start = time.monotonic()
    deadline = start + timeout
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    except OSError as e:
        return None, "connect: %s" % e, time.monotonic() - start
    try:
        s.sendall(("GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n" % path).encode())
        data = b""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None, "timed out after %.1f s (got %d bytes)" % (timeout, len(data)), time.monotonic() - start
            s.settimeout(left)
            try:
                part = s.recv(65536)
            except socket.timeout:
                continue
            if not part:
                break
            data += part
            head, sep, body = data.partition(b"\r\n\r\n")
            if sep:
                for line in head.split(b"\r\n")[1:]:
                    name, _, value = line.partition(b":")
                    if name.strip().lower() == b"content-length" and len(body) >= int(value):
                        break
                else:
                    continue
                break
    except OSError as e:
        return None, "%s" % e, time.monotonic() - start
    finally:
        s.close()
    head, _, body = data.partition(b"\r\n\r\n")
    try:
        status = int(head.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return None, "no status line in %r" % data[:80], time.monotonic() - start
    return status, body.decode("utf-8", "replace"), time.monotonic() - start


def probe(port, label, worst):
    """GET /metrics and /healthz from fresh clients; both within 2 s."""
    for path, needle in (("/metrics", "isoslice_serving 1"), ("/healthz", "SERVING")):
        status, body, seconds = http_get(port, path, 2.0)
        worst[0] = max(worst[0], seconds)
        ok = status == 200 and needle in body
        if not ok:
            check(False, "%s: GET %s answered 200 within 2 s (status %s, %.2f s: %s)"
                  % (label, path, status, seconds, body[:120].replace("\n", " ")))
        worst[1] += 1
        worst[2] += ok


class Trickler:
    """One connection that sends a request head a byte at a time."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.sock.setblocking(False)
        self.sock.send(b"GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        self.closed_at = None
        self.got = b""

    def tick(self, now):
        if self.closed_at is not None:
            return
        try:
            self.sock.send(b"a")
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return
            self.closed_at = now

    def poll(self, now):
        """Reads what the server sent; notes when it closed the connection."""
        if self.closed_at is not None:
            return
        try:
            part = self.sock.recv(65536)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return
            self.closed_at = now
            return
        if part:
            self.got += part
        else:
            self.closed_at = now


def phase_trickle(port, n, seconds):
    start = time.monotonic()
    tricklers = [Trickler(port) for _ in range(n)]
    print("opened %d trickling connections in %.2f s" % (n, time.monotonic() - start))
    end = start + seconds

    def trickle():  # a byte a second on every connection, on its own thread
        next_tick = time.monotonic()
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_tick:
                for t in tricklers:
                    t.tick(now)
                next_tick += 1.0
            open_socks = [t.sock for t in tricklers if t.closed_at is None]
            wait = max(0.0, min(next_tick, end) - time.monotonic())
            if open_socks:
                select.select(open_socks, [], [], wait)
            else:
                time.sleep(wait)
            now = time.monotonic()
            for t in tricklers:
                t.poll(now)

    thread = threading.Thread(target=trickle)
    thread.start()
    worst = [0.0, 0, 0]  # worst seconds, probes, probes ok
    while time.monotonic() < end - 2.5:
        probe(port, "%d trickling clients, t=%.1f s" % (n, time.monotonic() - start), worst)
        time.sleep(0.5)
    thread.join()
    check(worst[2] == worst[1] and worst[1] > 0,
          "with %d trickling clients: %d/%d fresh GETs of /metrics and /healthz answered within 2 s "
          "(worst %.2f s)" % (n, worst[2], worst[1], worst[0]))
    closed = [t.closed_at - start for t in tricklers if t.closed_at is not None]
    check(len(closed) == n,
          "the server closed %d/%d trickling connections within %.0f s%s"
          % (len(closed), n, seconds, " (last after %.1f s)" % max(closed) if closed else ""))
    served = sum(1 for t in tricklers if t.got.startswith(b"HTTP/1.1 200"))
    check(served == 0, "no trickling connection got a 200 (%d did)" % served)
    for t in tricklers:
        t.sock.close()


def phase_idle(port, n):
    start = time.monotonic()
    socks = []
    for _ in range(n):
        try:
            socks.append(socket.create_connection(("127.0.0.1", port), timeout=2))
        except OSError:
            pass  # refused: also fine
    opened = time.monotonic()
    print("opened %d of %d idle connections in %.2f s" % (len(socks), n, opened - start))
    worst = [0.0, 0, 0]
    for k in range(3):
        probe(port, "%d idle connections, probe %d" % (n, k), worst)
        time.sleep(0.3)
    check(worst[2] == worst[1],
          "with %d idle connections: %d/%d fresh GETs answered within 2 s (worst %.2f s)"
          % (n, worst[2], worst[1], worst[0]))
    # Which idle connections did the server close already (EOF or reset)?
    closed = 0
    deadline = opened + 1.0
    for s in socks:
        s.setblocking(False)
    while time.monotonic() < deadline:
        time.sleep(0.05)
    for s in socks:
        try:
            while True:  # a closed one may have sent a short 503 first
                if s.recv(65536) == b"":
                    closed += 1
                    break
        except OSError as e:
            if e.errno not in (errno.EAGAIN, errno.EWOULDBLOCK):
                closed += 1
    closed += n - len(socks)
    check(closed >= n - 256,
          "the server closed or refused %d of %d idle connections within a second "
          "(at least %d beyond 256 expected)" % (closed, n, n - 256))
    for s in socks:
        s.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("--trickle", type=int, default=80)
    ap.add_argument("--seconds", type=float, default=12)
    ap.add_argument("--idle", type=int, default=320)
    args = ap.parse_args()
    worst = [0.0, 0, 0]
    probe(args.port, "before any slow client", worst)
    check(worst[2] == worst[1], "fresh GETs answered before any slow client (%.2f s)" % worst[0])
    phase_trickle(args.port, args.trickle, args.seconds)
    if args.idle > 0:
        phase_idle(args.port, args.idle)
    worst = [0.0, 0, 0]
    time.sleep(0.5)
    probe(args.port, "after the slow clients", worst)
    check(worst[2] == worst[1], "fresh GETs answered after the slow clients left (%.2f s)" % worst[0])
    if failures:
        print("metrics_slow_clients: %d check(s) failed" % len(failures))
        sys.exit(1)
    print("metrics_slow_clients: all checks passed")


if __name__ == "__main__":
    main()
