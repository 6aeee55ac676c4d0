# bench/field_ports.sh — sourced by the field benchmarks: FIELD_SETS, an array of --set
# arguments that move field-loopback's Centre and seven devices to free loopback ports, so a
# benchmark never clashes with a test or another capture on the fixed ports.
mapfile -t FIELD_SETS < <(python3 - <<'PY'
import socket
socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
for s in socks:
    s.bind(("127.0.0.1", 0))
port = [s.getsockname()[1] for s in socks]
keys = ["field.centre"] + [f"field.cameras.{c}.addr" for c in range(4)] + [f"field.robots.{r}.addr" for r in range(3)]
for key, p in zip(keys, port):
    print("--set")
    print(f'{key}="127.0.0.1:{p}"')
PY
)
