"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1, which the
foxglove 0.30 SDK serves; foxglove.websocket.v1 offered too, the older name) for the
paul-viz tests: it connects like the Foxglove app, subscribes and reports
what arrived as one JSON object on stdout.

  foxglove_client.py measure URL SECONDS   subscribe to every channel, send a
                                           few malformed messages first, and
                                           report schema names, message
                                           rates, bytes/s and the scene's
                                           sphere centres (decoded from
                                           foxglove.SceneUpdate protobuf)
  foxglove_client.py stall URL SECONDS     subscribe to every channel and
                                           never read (a stuck viewer)

The protobuf decoding is done by hand from the wire format (field numbers of
Foxglove's SceneUpdate, SceneEntity, SpherePrimitive, Pose, Vector3,
Timestamp), so no protobuf package is needed.
"""

import asyncio
import json
import struct
import sys
import time

import websockets

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def varint(buf, i):
    shift = 0
    value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7


def fields(buf):
    """(field number, wire type, value) of a protobuf message."""
    i = 0
    out = []
    while i < len(buf):
        key, i = varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = varint(buf, i)
        elif wt == 1:
            v = struct.unpack_from("<d", buf, i)[0]
            i += 8
        elif wt == 2:
            n, i = varint(buf, i)
            v = bytes(buf[i : i + n])
            i += n
        elif wt == 5:
            v = struct.unpack_from("<f", buf, i)[0]
            i += 4
        else:
            raise ValueError("wire type %d" % wt)
        out.append((num, wt, v))
    return out


def first(buf, num, default=None):
    for n, _, v in fields(buf):
        if n == num:
            return v
    return default


def vector3(buf):
    f = {n: v for n, _, v in fields(buf)}
    return [f.get(1, 0.0), f.get(2, 0.0), f.get(3, 0.0)]


def timestamp_ns(buf):
    f = {n: v for n, _, v in fields(buf)}
    return f.get(1, 0) * 1_000_000_000 + f.get(2, 0)


def scene_spheres(payload):
    """The beacon entity's stamp and sphere centres (metres), green, red, blue."""
    for n, _, entity in fields(payload):
        if n != 2:  # SceneUpdate.entities
            continue
        ef = fields(entity)
        ident = next((v for k, _, v in ef if k == 3), b"").decode()
        if ident != "beacon":
            continue
        stamp = timestamp_ns(next((v for k, _, v in ef if k == 1), b""))
        centres = []
        for k, _, sphere in ef:
            if k == 9:  # SceneEntity.spheres
                pose = first(sphere, 1, b"")
                centres.append(vector3(first(pose, 1, b"")))
        if len(centres) == 3:
            return {"stamp_ns": stamp, "green": centres[0], "red": centres[1], "blue": centres[2]}
    return None


async def handshake(ws):
    """Reads until the first advertise; returns the server info and channels."""
    info = None
    channels = {}
    statuses = []
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not channels:
        msg = await asyncio.wait_for(ws.recv(), timeout=10)
        if isinstance(msg, bytes):
            continue
        m = json.loads(msg)
        if m.get("op") == "serverInfo":
            info = m
        elif m.get("op") == "advertise":
            for c in m["channels"]:
                channels[c["id"]] = c
        elif m.get("op") == "status":
            statuses.append(m.get("message", ""))
    return info, channels, statuses


async def subscribe_all(ws, channels):
    subs = {}
    for i, (cid, c) in enumerate(sorted(channels.items()), start=1):
        subs[i] = c
    await ws.send(
        json.dumps(
            {"op": "subscribe", "subscriptions": [{"id": i, "channelId": c["id"]} for i, c in subs.items()]}
        )
    )
    return subs


async def measure(url, seconds):
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        info, channels, statuses = await handshake(ws)
        # Malformed messages a careless client may send: the server must
        # ignore them and keep streaming.
        await ws.send("this is not json")
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": "nope"}))
        await ws.send(json.dumps({"op": "no-such-op"}))
        await ws.send(b"\x07\x00garbage")
        subs = await subscribe_all(ws, channels)
        counts = {}
        nbytes = {}
        scenes = []
        total = 0
        t0 = time.monotonic()
        end = t0 + seconds
        first_at = {}
        last_at = {}
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=left)
            except asyncio.TimeoutError:
                break
            now = time.monotonic()
            total += len(msg)
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    for c in m["channels"]:
                        channels[c["id"]] = c
                elif m.get("op") == "status":
                    statuses.append(m.get("message", ""))
                continue
            if len(msg) < 13 or msg[0] != 1:
                continue
            sub_id = struct.unpack_from("<I", msg, 1)[0]
            payload = msg[13:]
            c = subs.get(sub_id)
            if c is None:
                continue
            topic = c["topic"]
            counts[topic] = counts.get(topic, 0) + 1
            nbytes[topic] = nbytes.get(topic, 0) + len(msg)
            first_at.setdefault(topic, now)
            last_at[topic] = now
            if c.get("schemaName") == "foxglove.SceneUpdate":
                s = scene_spheres(payload)
                if s is not None:
                    scenes.append(s)
        elapsed = time.monotonic() - t0
        rates = {}
        for t, n in counts.items():
            span = last_at[t] - first_at[t]
            rates[t] = (n - 1) / span if n > 1 and span > 0 else 0.0
        report = {
            "server": (info or {}).get("name", ""),
            "schemas": {c["topic"]: c.get("schemaName", "") for c in channels.values()},
            "encodings": {c["topic"]: c.get("encoding", "") for c in channels.values()},
            "counts": counts,
            "rates_hz": rates,
            "bytes_per_s": {t: b / elapsed for t, b in nbytes.items()},
            "total_bytes_per_s": total / elapsed,
            "seconds": elapsed,
            "statuses": statuses,
            "scenes": scenes,
        }
        print(json.dumps(report))


async def stall(url, seconds):
    # max_queue=1: once one message is buffered, the client stops reading
    # from the socket, and the server's sends back up.
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, max_queue=1) as ws:
        _, channels, _ = await handshake(ws)
        await subscribe_all(ws, channels)
        await asyncio.sleep(seconds)
    print(json.dumps({"stalled_s": seconds}))


def main():
    mode, url, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    try:
        if mode == "measure":
            asyncio.run(measure(url, seconds))
        elif mode == "stall":
            asyncio.run(stall(url, seconds))
        else:
            raise SystemExit("unknown mode " + mode)
    except websockets.exceptions.ConnectionClosed as e:
        # A stalled client may be dropped by the server: that is allowed.
        print(json.dumps({"closed": str(e)}))


if __name__ == "__main__":
    main()
