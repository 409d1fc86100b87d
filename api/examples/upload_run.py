#!/usr/bin/env python3
"""Bench-rig uploader: send a log to mrlab and print the run (standard library only).

    MRLAB_TOKEN=mrlab_... python upload_run.py run.csv --rig bench-a --kind staircase \
        --tubing-ft 40 --tags nightly [--url http://127.0.0.1:8000] [--wait]

The file streams from disk (never whole in memory). Exit code 0 on success, 1 when the
service rejects the upload (its problem-details reason is printed), 2 on usage errors.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path


def multipart(path: Path, fields: dict[str, str], boundary: str):
    """(content length, iterator of body pieces) for one file part plus text fields."""
    head = b""
    for k, v in fields.items():
        head += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{k}\"\r\n\r\n{v}\r\n").encode()
    head += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"{path.name}\"\r\n"
             "Content-Type: application/octet-stream\r\n\r\n").encode()
    tail = f"\r\n--{boundary}--\r\n".encode()

    def pieces():
        yield head
        with open(path, "rb") as fh:
            while chunk := fh.read(1 << 20):
                yield chunk
        yield tail

    return len(head) + path.stat().st_size + len(tail), pieces()


def request(url: str, token: str, *, data=None, length=None, ctype=None):
    req = urllib.request.Request(url, data=data, method="POST" if data is not None else "GET")
    req.add_header("Authorization", f"Bearer {token}")
    if ctype:
        req.add_header("Content-Type", ctype)
    if length is not None:
        req.add_header("Content-Length", str(length))
    with urllib.request.urlopen(req, timeout=600) as resp:
        return resp.status, json.loads(resp.read())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path)
    p.add_argument("--rig", required=True)
    p.add_argument("--kind")
    p.add_argument("--tubing-ft", dest="tubing_length_ft")
    p.add_argument("--tubing-m", dest="tubing_length_m")
    p.add_argument("--operator")
    p.add_argument("--fluid")
    p.add_argument("--notes")
    p.add_argument("--tags")
    p.add_argument("--clock-epoch", dest="clock_epoch")
    p.add_argument("--url", default=os.environ.get("MRLAB_URL", "http://127.0.0.1:8000"))
    p.add_argument("--wait", action="store_true", help="wait for a background ingest job to finish")
    args = p.parse_args(argv)
    token = os.environ.get("MRLAB_TOKEN")
    if not token:
        print("set MRLAB_TOKEN to a token with the upload scope", file=sys.stderr)
        return 2
    if not args.file.is_file():
        print(f"no such file: {args.file}", file=sys.stderr)
        return 2
    fields = {k: v for k, v in vars(args).items()
              if k not in ("file", "url", "wait") and v is not None}
    boundary = uuid.uuid4().hex
    length, body = multipart(args.file, fields, boundary)
    try:
        code, out = request(f"{args.url}/api/v1/runs", token, data=body, length=length,
                            ctype=f"multipart/form-data; boundary={boundary}")
        if code == 202 and args.wait:
            job_url = f"{args.url}{out['links']['self']}"
            while out["status"] in ("queued", "running"):
                time.sleep(1)
                code, out = request(job_url, token)
            if out["status"] == "failed":
                print(json.dumps(out["problem"], indent=2), file=sys.stderr)
                return 1
    except urllib.error.HTTPError as err:
        try:
            problem = json.loads(err.read())
        except ValueError:
            problem = {"status": err.code, "detail": err.reason}
        print(f"rejected ({problem.get('status')}): {problem.get('detail')}", file=sys.stderr)
        return 1
    except urllib.error.URLError as err:
        print(f"cannot reach {args.url}: {err.reason}", file=sys.stderr)
        return 1
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
