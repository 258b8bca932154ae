#!/usr/bin/env python3
"""A program driving `motionstream serve` (docs/studio.md): opens a session of its own,
sends the instructions one after another, follows the session's event stream until every
instruction has finished, saves the joints of the whole motion, and ends the session.
Python's standard library only.

    python3 scripts/serve_client.py --url http://127.0.0.1:8080 --out joints.npy \\
        "a person walks forward" "a person waves" "jumps up"

Prints one JSON object: the session id, each instruction's id and frames, the frames
received as events, and the saved file's size. Exit status 1 with the server's message
when it refuses something.
"""
import argparse
import json
import sys
import urllib.error
import urllib.request


def call(url, method="GET", body=None):
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:  # the server's {"error": ...}
        sys.exit(f"{method} {url}: {error.code} {json.loads(error.read()).get('error')}")


def events(url):
    """Server-Sent Events as (type, data) pairs, as they arrive."""
    with urllib.request.urlopen(url, timeout=60) as stream:
        kind, data = None, None
        for raw in stream:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: "):
                data = json.loads(line[6:])
            elif line == "" and kind:
                yield kind, data
                kind, data = None, None


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--out", default="joints.npy")
    parser.add_argument("--seconds", type=float, default=None, help="motion per instruction (default: estimated)")
    parser.add_argument("instructions", nargs="+")
    args = parser.parse_args()
    base = args.url.rstrip("/")

    _, body = call(base + "/api/sessions", "POST")
    session = json.loads(body)["id"]
    api = f"{base}/api/sessions/{session}"
    sent = []
    for text in args.instructions:
        _, body = call(api + "/instructions", "POST", {"text": text, "seconds": args.seconds})
        sent.append({"id": json.loads(body)["id"], "text": text, "frames": None})

    frames_received = 0
    waiting = {s["id"] for s in sent}
    for kind, data in events(api + "/events"):
        if kind == "frames":
            frames_received += len(data["millimetres"])
        elif kind in ("finished", "failed") and data["id"] in waiting:
            waiting.discard(data["id"])
            for s in sent:
                if s["id"] == data["id"]:
                    s["frames"] = data.get("frames")
                    s["error"] = data.get("error")
            if not waiting:
                break

    _, joints = call(api + "/joints.npy")
    with open(args.out, "wb") as f:
        f.write(joints)
    call(api, "DELETE")
    print(json.dumps({"session": session, "instructions": sent, "frames_received": frames_received,
                      "saved": args.out, "saved_bytes": len(joints)}))


if __name__ == "__main__":
    main()
