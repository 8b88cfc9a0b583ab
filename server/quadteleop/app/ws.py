"""The WebSocket endpoint ``/ws``: checks every frame, then hands it to the hub and the loop.

Order of checks per frame: text only; at most 4 KiB (else the socket is closed with 1009);
rate limit (500 messages/s per client: the excess is dropped, with one error a second);
JSON and the message models of :mod:`.protocol`; then the rules (only the driver's input,
filter, clear and reset count; anyone may e-stop). Every rejected message gets an ``error``
and changes nothing.
"""

from __future__ import annotations

import logging
import time

from fastapi import APIRouter, WebSocket
from starlette.websockets import WebSocketDisconnect

from .auth import origin_ok, token_ok
from .protocol import MAX_FRAME_BYTES, ControlMsg, FilterMsg, InputMsg, ProtocolError, parse_client

log = logging.getLogger("quadteleop.ws")
router = APIRouter()


def _error(client, code: str, message: str, seq: int | None = None) -> None:
    client.send({"type": "error", "code": code, "message": message, "seq": seq})


@router.websocket("/ws")
async def websocket_endpoint(ws: WebSocket) -> None:
    ctx = ws.app.state.ctx
    settings = ctx.settings
    if not token_ok(ws, settings.token):
        await ws.accept()
        await ws.close(code=1008, reason="missing or wrong token")
        return
    if not origin_ok(ws, settings.allow_origins):
        await ws.accept()
        await ws.close(code=1008, reason="origin not allowed")
        return
    await ws.accept()
    hub = ctx.hub
    client = hub.register(ws)
    try:
        while True:
            frame = await ws.receive()
            if frame["type"] == "websocket.disconnect":
                break
            text = frame.get("text")
            if text is None:
                data = frame.get("bytes") or b""
                if len(data) > MAX_FRAME_BYTES:
                    await ws.close(code=1009, reason="message too big (4 KiB at most)")
                    break
                _error(client, "bad_json", "binary frames are not accepted: send JSON text")
                continue
            if len(text) > MAX_FRAME_BYTES or len(text.encode("utf-8", "replace")) > MAX_FRAME_BYTES:
                await ws.close(code=1009, reason="message too big (4 KiB at most)")
                break
            admit, tell = client.admit(time.monotonic())
            if not admit:
                if tell:
                    _error(client, "rate_limited",
                           f"more than {500} messages/s: the excess is dropped")
                continue
            try:
                msg = parse_client(text)
            except ProtocolError as exc:
                _error(client, exc.code, exc.message, exc.seq)
                continue
            handle_message(ctx, client, msg)
    except WebSocketDisconnect:
        pass
    except Exception:  # never let one socket take anything else down
        log.exception("websocket %s failed", client.id)
    finally:
        hub.unregister(client)


def handle_message(ctx, client, msg) -> None:
    """Apply one valid message from ``client`` (errors go back to it)."""
    hub, loop = ctx.hub, ctx.loop
    state = loop.latest or {}
    estopped = bool(state.get("safety", {}).get("estop"))
    is_driver = hub.driver == client.id
    if isinstance(msg, InputMsg):
        if not is_driver:
            who = hub.driver or "nobody"
            _error(client, "not_driver", f"input refused: {who} drives; send take first", msg.seq)
        elif estopped:
            _error(client, "estopped", "input refused during an e-stop: send clear first", msg.seq)
        else:
            loop.send_input(client.id, msg.seq, msg.v, msg.r, msg.deadman, msg.client_time)
        return
    if isinstance(msg, FilterMsg):
        if not is_driver:
            _error(client, "not_driver", "only the driver may switch the filter")
        else:
            loop.control("filter", mode=msg.mode)
        return
    assert isinstance(msg, ControlMsg)
    action = msg.action
    if action == "estop":
        loop.control("estop", by=client.id)
    elif action == "take":
        err = hub.take(client, msg.force)
        if err:
            _error(client, "driver_busy", err)
    elif action == "release":
        err = hub.release(client)
        if err:
            _error(client, "not_driver", err)
    elif action in ("clear", "reset"):
        if not is_driver:
            _error(client, "not_driver", f"only the driver may {action}: send take first")
        else:
            loop.control(action)
