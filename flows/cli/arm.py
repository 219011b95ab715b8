"""`twinframe arm simulate` (a simulated DOFBOT on loopback) and `twinframe point` (the students' prompt loop)."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable, Optional

from twinframe.core.errors import TwinframeError

_STOP = {"", "q", "quit", "exit", "bye"}


def add_commands(sub) -> None:
    a = sub.add_parser("arm", help="the simulated DOFBOT")
    a.add_argument("action", choices=["simulate"])
    a.add_argument("--tcp", metavar="HOST:PORT", help="listen on this loopback address, e.g. 127.0.0.1:6104")
    a.add_argument("--pty", action="store_true", help="also serve on a serial pseudo-terminal (path printed)")
    a.add_argument("--image", type=Path, help="also serve this picture as the robot's image server does")
    a.add_argument("--image-tcp", default="127.0.0.1:6103", metavar="HOST:PORT")
    a.add_argument("--move-ms", type=int, default=2000, help="how long each seed-tcp move takes (default 2000)")
    a.set_defaults(func=_simulate)

    p = sub.add_parser("point", help="point the arm at a colour on the wheel, asking again until you stop")
    p.add_argument("request", nargs="?", help='e.g. "point to the orange colour"; omitted: asked for')
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--image", type=Path, help="a picture of the wheel")
    src.add_argument("--camera", type=int, help="an OpenCV camera index")
    src.add_argument("--server", metavar="HOST:PORT", help="the robot's image server, e.g. 192.0.2.7:6103")
    p.add_argument("--link", help="the arm: socket://HOST:PORT or a serial device; omitted: plan only")
    p.add_argument("--protocol", choices=["seed-tcp", "yahboom-serial"], default="seed-tcp")
    p.add_argument("--execute", action="store_true", help="really move the arm (default: dry run)")
    p.add_argument("--backend", default="colour", help="quadrant backend (default: colour, offline)")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    p.add_argument("--store", type=Path)
    p.add_argument("--json", action="store_true", help="one JSON object per request on stdout")
    p.add_argument("--debug", action="store_true")
    p.set_defaults(func=_point)


def _simulate(args) -> int:
    from twinframe.hardware.simulator import serve

    jpeg = args.image.read_bytes() if args.image else None
    serve(args.tcp, args.pty, seed_move_ms=args.move_ms, image_jpeg=jpeg, image_tcp=args.image_tcp)
    return 0


def pointing_config(request: str, args) -> dict:
    capture = ({"image": str(args.image.resolve())} if args.image else
               {"camera": args.camera} if args.camera is not None else {"server": args.server})
    cfg = {"flow": "pointing", "task": request, "name": "point", "capture": capture,
           "backends": {"quadrant": args.backend}}
    if args.link:
        cfg["arm"] = {"link": args.link, "protocol": args.protocol, "execute": bool(args.execute)}
    return cfg


def _point(args, ask: Callable[[str], str] = input, say: Callable[[str], None] = None) -> int:
    from twinframe.flows import api

    say = say or (lambda m: print(m, file=sys.stderr, flush=True))
    request: Optional[str] = args.request
    failures = 0
    while True:
        if request is None:
            try:
                request = ask("what should the arm point to? (empty line to stop) > ")
            except EOFError:
                break
        if request.strip().lower() in _STOP:
            break
        loaded = api.load(None, args.set, data=pointing_config(request, args))
        result = api.execute(loaded, store=api.open_store(loaded.cfg, args.store), notice=say)
        out = result.as_json()
        if args.json:
            print(json.dumps(out), flush=True)
        say(_describe(out, result.error))
        if result.error is not None and out.get("quadrant") != "not_recognized":
            failures += 1
        request = None
    return 1 if failures else 0


def _describe(out: dict, error: Optional[TwinframeError]) -> str:
    q = out.get("quadrant")
    if q == "not_recognized":
        return ("not recognized: " + (out.get("answer", {}).get("reason") or "the answer names no quadrant")
                + ". Please ask again, naming a colour on the wheel (for example: point to the orange colour).")
    if error is not None:
        return f"could not point: {error}"
    t = ", ".join(f"{v:.3f}" for v in out.get("target_base", []))
    d = out.get("dispatch")
    if d is None:
        return f"{q.replace('_', ' ')}: the centroid is at [{t}] m in the base frame (no arm given: --link)"
    what = "sent to the arm" if d["executed"] else "planned (dry run; --execute to move)"
    return f"{q.replace('_', ' ')}: pointing at [{t}] m in the base frame, {len(d['commands'])} commands {what}"



