#!/usr/bin/env python3
"""A Foxglove WebSocket viewer that never reads: it connects with the foxglove.sdk.v1
subprotocol, reads the channel advertisements, subscribes to every channel, then stops
reading (with a small receive buffer) until it is killed. bench/field.sh runs it with
SLOW_VIEWER=1 to show that a stalled viewer does not delay the capture's control loop.

Usage: bench/slow_viewer.py HOST:PORT   (retries the connection for up to 10 s)
"""
import base64, json, os, socket, struct, sys, time


def connect(host, port):
    deadline = time.monotonic() + 10
    while True:
        try:
            s = socket.socket()
            # A small receive buffer: the server's send queue fills at once.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect((host, port))
            return s
        except OSError:
            s.close()
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def handshake(s, host, port):
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(4096)
    head, rest = buf.split(b"\r\n\r\n", 1)
    if b" 101 " not in head.split(b"\r\n")[0]:
        sys.exit(f"slow_viewer: handshake refused: {head[:200]!r}")
    return rest


def frames(s, buf, seconds):
    """Server frames (unmasked) for a few seconds: (opcode, payload)."""
    deadline = time.monotonic() + seconds
    s.settimeout(0.2)
    while time.monotonic() < deadline:
        while len(buf) >= 2:
            op, n, off = buf[0] & 0x0F, buf[1] & 0x7F, 2
            if n == 126:
                if len(buf) < 4:
                    break
                n, off = struct.unpack(">H", buf[2:4])[0], 4
            elif n == 127:
                if len(buf) < 10:
                    break
                n, off = struct.unpack(">Q", buf[2:10])[0], 10
            if len(buf) < off + n:
                break
            yield op, buf[off:off + n]
            buf = buf[off + n:]
        try:
            chunk = s.recv(65536)
        except socket.timeout:
            continue
        if not chunk:
            return
        buf += chunk


def send_text(s, text):
    data, mask = text.encode(), os.urandom(4)
    n = len(data)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
    s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def main():
    host, port = sys.argv[1].rsplit(":", 1)
    port = int(port)
    s = connect(host, port)
    rest = handshake(s, host, port)
    channels = set()
    # Advertisements come as the recorder opens channels: collect them for 3 s.
    for op, payload in frames(s, rest, 3.0):
        if op == 1:
            msg = json.loads(payload)
            if msg.get("op") == "advertise":
                channels.update(c["id"] for c in msg["channels"])
    subs = [{"id": i, "channelId": c} for i, c in enumerate(sorted(channels))]
    send_text(s, json.dumps({"op": "subscribe", "subscriptions": subs}))
    print(f"slow_viewer: subscribed to {len(subs)} channels; not reading from now on", file=sys.stderr, flush=True)
    while True:
        time.sleep(3600)


if __name__ == "__main__":
    main()
