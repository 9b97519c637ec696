"""The console's web application (FastAPI): the page, the REST API and the websocket.

Reading (the page, `GET /api/...`, `/ws`) is open on the local machine; every request that
changes the mission (`POST`/`PUT`) needs the bearer token, and goes through the source's
`Dispatch`, which validates it and sends it to the team (`bnmrta.mission.requests`): the server
never signs anything but a validated request. Bad input is one line naming the field, with a
4xx status: 401 without the token, 404 for an unknown robot or task, 409 when the source takes
no requests (a replay, a mission that is over), 422 for a request that does not validate.

The websocket sends a snapshot, then one message per frame of the source (ten a second) with
everything that changed since the previous one (`MissionView.delta`): however fast events
arrive, they come in frames, and frames closer together than `SPACING` x `interval` share a
message, so a page that falls behind gets the latest state in one message, never a backlog.
Each message is stamped with a sequence number and the server's send time so the page can tell
what it missed and how late it is.

OpenAPI at `/openapi.json`; `/docs` is a page of the package listing it (no CDN).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from importlib.resources import files
from typing import Annotated, Any

from fastapi import Body, FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field
from starlette.websockets import WebSocketState

from bnmrta.core.domain import Priority, Task
from bnmrta.errors import InputError
from bnmrta.serve.auth import bearer, is_local, token_matches
from bnmrta.serve.source import NotAccepting, Source

STATIC = files("bnmrta.serve") / "static"

#: seconds between two websocket messages to one page (ten a second)
INTERVAL = 0.1
#: a page's websocket sends a change no sooner than this share of INTERVAL after its previous
#: message: a source's 10 Hz frames each get their message even when the run's thread, busy,
#: hands two over 30 ms apart (at 0.5, one in ten was merged into the next under load), and
#: what arrives together (a burst, or frames made while the page's last message was sent)
#: goes in one message
SPACING = 0.2


class PriorityChange(BaseModel):
    """The new priority of a task."""

    priority: Priority = Field(description="high, medium or low")


class Accepted(BaseModel):
    """A request the console validated and sent to the team."""

    accepted: bool = True
    request: dict[str, Any]


def _one_line(err: RequestValidationError) -> str:
    """FastAPI's validation errors as one line naming the field."""
    parts = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{loc}: {e.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


def create_app(source: Source, token: str, *, interval: float = INTERVAL) -> FastAPI:
    """The console of `source`; `token` authorises the requests that change the mission."""
    app = FastAPI(title=f"bnmrta console: {source.mission.name}", version="1",
                  docs_url=None, redoc_url=None,
                  description="State of a multi-robot mission and its run-time requests. "
                              "Requests that change the mission need "
                              "`Authorization: Bearer TOKEN`.")
    app.state.stats = {"ws_sent": 0, "ws_clients": 0}

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _one_line(exc)}, status_code=422)

    @app.exception_handler(InputError)
    async def bad_input(_: Request, exc: InputError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(NotAccepting)
    async def not_accepting(_: Request, exc: NotAccepting) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    def may_read(request: Request) -> None:
        client = request.client.host if request.client else None
        if not is_local(client) and not token_matches(
                token, bearer(request.headers.get("authorization"))
                or request.query_params.get("token")):
            raise HTTPException(401, "reading from another machine needs the token",
                                headers={"WWW-Authenticate": "Bearer"})

    def may_write(request: Request) -> None:
        given = bearer(request.headers.get("authorization"))
        if given is None:
            raise HTTPException(401, "this request changes the mission: it needs "
                                     "'Authorization: Bearer TOKEN'",
                                headers={"WWW-Authenticate": "Bearer"})
        if not token_matches(token, given):
            raise HTTPException(401, "bad token", headers={"WWW-Authenticate": "Bearer"})

    def robot_known(rid: str) -> None:
        if rid not in {r["id"] for r in source.part("robots")}:
            raise HTTPException(404, f"robot {rid}: no such robot in mission "
                                     f"{source.mission.name}")

    def task_known(tid: str) -> dict[str, Any]:
        for t in source.part("tasks"):
            if t["id"] == tid:
                return dict(t)
        raise HTTPException(404, f"task {tid}: no such task in mission {source.mission.name}")

    def submit(request: Request, doc: dict[str, Any]) -> Accepted:
        may_write(request)
        where = f"{request.method} {request.url.path}"
        return Accepted(request=source.submit(doc, where))

    # ------------------------------------------------------------------ the page
    @app.get("/", include_in_schema=False)
    def page(request: Request) -> Response:
        may_read(request)
        return FileResponse(str(STATIC / "index.html"), media_type="text/html")

    @app.get("/docs", include_in_schema=False)
    def docs(request: Request) -> Response:
        may_read(request)
        return FileResponse(str(STATIC / "docs.html"), media_type="text/html")

    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")

    # ------------------------------------------------------------------ reading
    @app.get("/api/state", summary="The whole state a viewer sees")
    def state(request: Request, t: float | None = None) -> dict[str, Any]:
        """Map, robots, tasks, MRTA processes, the last events. `t`: the state at that
        mission time (a replayed report only)."""
        may_read(request)
        return source.snapshot(t)

    @app.get("/api/mission", summary="The mission as its file describes it")
    def mission(request: Request) -> dict[str, Any]:
        may_read(request)
        return {"mode": source.mode, **source.mission.model_dump(mode="json")}

    @app.get("/api/robots", summary="Every robot: pose, battery, status, held task")
    def robots(request: Request, t: float | None = None) -> list[dict[str, Any]]:
        may_read(request)
        return source.part("robots", t)

    @app.get("/api/robots/{rid}", summary="One robot")
    def robot(request: Request, rid: str) -> dict[str, Any]:
        may_read(request)
        for r in source.part("robots"):
            if r["id"] == rid:
                return dict(r)
        raise HTTPException(404, f"robot {rid}: no such robot in mission "
                                 f"{source.mission.name}")

    @app.get("/api/tasks", summary="Every task: status, holders, priority")
    def tasks(request: Request, t: float | None = None) -> list[dict[str, Any]]:
        may_read(request)
        return source.part("tasks", t)

    @app.get("/api/tasks/{tid}", summary="One task")
    def task(request: Request, tid: str) -> dict[str, Any]:
        may_read(request)
        return task_known(tid)

    @app.get("/api/processes", summary="The MRTA processes: rate tables and allocations")
    def processes(request: Request, t: float | None = None) -> list[dict[str, Any]]:
        may_read(request)
        return source.part("processes", t)

    @app.get("/api/events", summary="The last events of the mission")
    def events(request: Request, limit: int = 100,
               t: float | None = None) -> list[dict[str, Any]]:
        may_read(request)
        return source.part("events", t)[-max(0, limit):] if limit > 0 else []

    # ------------------------------------------------------------------ requests
    task_schema = Task.model_json_schema()
    task_body = {"requestBody": {"required": True, "content": {"application/json": {
        "schema": task_schema,
        "example": {"id": "T9", "skills": ["driving", "camera"], "target": [10.0, 20.0],
                    "priority": "high"}}}}}

    @app.post("/api/tasks", status_code=202, response_model=Accepted,
              summary="Add a task to the running mission", openapi_extra=task_body)
    async def add_task(request: Request) -> Accepted:
        """The task's fields as in a mission file; it is released now."""
        may_write(request)
        try:
            doc = await request.json()
        except ValueError:
            raise HTTPException(422, "body: not JSON") from None
        if not isinstance(doc, dict):
            raise HTTPException(422, "body: a task object is expected")
        return submit(request, {"op": "add_task", "task": doc})

    @app.post("/api/tasks/{tid}/cancel", status_code=202, response_model=Accepted,
              summary="Cancel a task")
    def cancel_task(request: Request, tid: str) -> Accepted:
        may_write(request)
        task_known(tid)
        return submit(request, {"op": "cancel_task", "task": tid})

    @app.put("/api/tasks/{tid}/priority", status_code=202, response_model=Accepted,
             summary="Change a task's priority")
    def set_priority(request: Request, tid: str,
                     change: Annotated[PriorityChange, Body()]) -> Accepted:
        may_write(request)
        task_known(tid)
        return submit(request, {"op": "set_priority", "task": tid,
                                "priority": change.priority.value})

    @app.post("/api/robots/{rid}/out-of-service", status_code=202, response_model=Accepted,
              summary="Take a robot out of service")
    def out_of_service(request: Request, rid: str) -> Accepted:
        may_write(request)
        robot_known(rid)
        return submit(request, {"op": "robot_out", "robot": rid})

    @app.post("/api/robots/{rid}/in-service", status_code=202, response_model=Accepted,
              summary="Return a robot to service")
    def in_service(request: Request, rid: str) -> Accepted:
        may_write(request)
        robot_known(rid)
        return submit(request, {"op": "robot_in", "robot": rid})

    @app.post("/api/requests", status_code=202, response_model=Accepted,
              summary="Any run-time request, as `bnmrta.mission.requests` reads it")
    async def any_request(request: Request) -> Accepted:
        """`{"op": "add_task" | "cancel_task" | "set_priority" | "robot_out" | "robot_in",
        ...}`, with an optional `id`."""
        may_write(request)
        try:
            doc = await request.json()
        except ValueError:
            raise HTTPException(422, "body: not JSON") from None
        if not isinstance(doc, dict):
            raise HTTPException(422, "body: a request object is expected")
        return submit(request, doc)

    # ------------------------------------------------------------------ live updates
    @app.websocket("/ws")
    async def updates(ws: WebSocket) -> None:
        client = ws.client.host if ws.client else None
        if not is_local(client) and not token_matches(token, ws.query_params.get("token")):
            await ws.close(code=1008, reason="reading from another machine needs the token")
            return
        await ws.accept()
        app.state.stats["ws_clients"] += 1
        gone = asyncio.Event()

        async def reader() -> None:
            try:
                while True:
                    msg = await ws.receive()
                    if msg["type"] == "websocket.disconnect":
                        break
            except (WebSocketDisconnect, RuntimeError):
                pass
            gone.set()
        listener = asyncio.create_task(reader())
        seq = 0
        try:
            snap = source.snapshot()
            rev = int(snap["rev"])
            await ws.send_text(json.dumps({"type": "snapshot", "seq": seq,
                                           "sent_at": time.time(), **snap}))
            loop = asyncio.get_running_loop()
            changed = asyncio.Event()

            def notify() -> None:           # on the feeding thread: hand over, nothing more
                loop.call_soon_threadsafe(changed.set)
            unlisten = source.listen(notify)
            last = loop.time()
            while not gone.is_set():
                # a frame is sent as soon as it arrives, but never sooner than SPACING x
                # interval after the previous message: frames closer together are coalesced
                changed.clear()
                if source.rev() == rev:
                    waiter = asyncio.ensure_future(changed.wait())
                    ender = asyncio.ensure_future(gone.wait())
                    await asyncio.wait({waiter, ender}, timeout=1.0,
                                       return_when=asyncio.FIRST_COMPLETED)
                    waiter.cancel()
                    ender.cancel()
                    continue
                spare = last + SPACING * interval - loop.time()
                if spare > 0:
                    await asyncio.sleep(spare)
                last = loop.time()
                d = source.delta(rev)
                rev = int(d["rev"])
                seq += 1
                await ws.send_text(json.dumps({"type": "delta", "seq": seq,
                                               "sent_at": time.time(), **d}))
                app.state.stats["ws_sent"] += 1
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            with contextlib.suppress(NameError):
                unlisten()
            listener.cancel()
            app.state.stats["ws_clients"] -= 1
            if ws.application_state == WebSocketState.CONNECTED:
                with contextlib.suppress(WebSocketDisconnect, RuntimeError, ConnectionError):
                    await ws.close()

    @app.get("/api/console", summary="The console itself: mode and websocket counters")
    def console(request: Request) -> dict[str, Any]:
        may_read(request)
        return {"mode": source.mode, "mission": source.mission.name,
                "interval": interval, **app.state.stats}

    return app
