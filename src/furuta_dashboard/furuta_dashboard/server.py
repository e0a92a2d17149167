"""The dashboard's web server: the page, its WebSocket and its JSON API (tornado).

It runs on a thread of its own with its own asyncio loop, so neither the
node's executor nor a slow page holds the other up. Pushes go out at
``push_rate_hz``: what the streams kept since the last push, and the status
(mode, the graph's health, recording and scenario progress). Every request
that touches the graph runs on :class:`~furuta_dashboard.operations.Operations`'
worker thread; a report (minutes) on a thread of its own.
"""
from __future__ import annotations

import asyncio
import json
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Optional

import tornado.netutil
import tornado.web
import tornado.websocket
from tornado.httpserver import HTTPServer

from .operations import OperationError, Operations


def _json(value: Any) -> str:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v
    return json.dumps(clean(value))


class _Api(tornado.web.RequestHandler):
    def initialize(self, server: "DashboardServer") -> None:
        self.server = server

    def reply(self, value: Any, status: int = 200) -> None:
        self.set_status(status)
        self.set_header("Content-Type", "application/json")
        self.set_header("Cache-Control", "no-store")
        self.finish(_json(value))

    def body(self) -> dict:
        try:
            value = json.loads(self.request.body or b"{}")
        except ValueError:
            raise tornado.web.HTTPError(400, "the body is not JSON") from None
        if not isinstance(value, dict):
            raise tornado.web.HTTPError(400, "the body is not a JSON object")
        return value

    async def run(self, fn: Callable, *args, pool: str = "ops") -> None:
        try:
            self.reply({"ok": True, "result": await self.server.call(fn, *args, pool=pool)})
        except OperationError as exc:
            self.reply({"ok": False, "reason": str(exc)}, 409)

    def write_error(self, status_code: int, **kwargs) -> None:
        exc = kwargs.get("exc_info", (None, None))[1]
        reason = getattr(exc, "log_message", None) or self._reason
        self.reply({"ok": False, "reason": reason}, status_code)


class _Nodes(_Api):
    async def get(self) -> None:
        await self.run(self.server.ops.panel_nodes)


class _Params(_Api):
    async def get(self, node: str) -> None:
        await self.run(self.server.ops.describe, node)

    async def post(self, node: str) -> None:
        values = self.body().get("values")
        if not isinstance(values, dict) or not values:
            raise tornado.web.HTTPError(400, "give values: {name: value, ...}")
        ok, reason, now = await self.server.call(self.server.ops.set, node, values)
        self.reply({"ok": ok, "reason": reason, "values": now}, 200 if ok else 409)


class _Record(_Api):
    async def post(self) -> None:
        body = self.body()
        if body.get("action") == "start":
            await self.run(self.server.ops.start_recording, str(body.get("name", "")))
        elif body.get("action") == "stop":
            await self.run(self.server.ops.stop_recording)
        else:
            raise tornado.web.HTTPError(400, "action: start (with name) or stop")


class _Scenario(_Api):
    async def post(self) -> None:
        body = self.body()
        if body.get("action") == "cancel":
            await self.run(self.server.ops.cancel_scenario)
        else:
            await self.run(self.server.ops.start_scenario, str(body.get("name", "")))


class _Runs(_Api):
    async def get(self) -> None:
        await self.run(self.server.ops.runs, pool="reports")

    async def post(self) -> None:
        body = self.body()
        kind = body.get("kind")
        if kind not in ("report", "gap"):
            raise tornado.web.HTTPError(400, "kind: report or gap")
        await self.run(self.server.ops.make_report, str(body.get("name", "")), kind,
                       pool="reports")


class _Socket(tornado.websocket.WebSocketHandler):
    def initialize(self, server: "DashboardServer") -> None:
        self.server = server

    def check_origin(self, origin: str) -> bool:
        # Only the page this server served: another site open in the same browser
        # must not drive the rig through it.
        host = self.request.headers.get("Host", "")
        return origin.split("://", 1)[-1] == host

    def open(self) -> None:
        self.server.clients.add(self)
        self.write_message(_json(self.server.snapshot()))

    def on_close(self) -> None:
        self.server.clients.discard(self)


class DashboardServer:
    """Serve the page on ``host:port`` from a thread; :meth:`push` from the loop's timer.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0: any free one; :attr:`port` says which).
    ops : Operations
    snapshot : callable
        ``snapshot() -> dict``: everything a page that connects needs.
    frame : callable
        ``frame() -> dict``: what is new since the last frame.
    push_period_s : callable
        ``push_period_s() -> float``, read at every push (a live parameter).
    runs_dir, vendor_dir : Path
    """

    def __init__(self, host: str, port: int, ops: Operations, snapshot: Callable[[], dict],
                 frame: Callable[[], dict], push_period_s: Callable[[], float], *,
                 runs_dir: Path, vendor_dir: Path) -> None:
        self.host, self.port = host, port
        self.ops, self.snapshot, self.frame = ops, snapshot, frame
        self.push_period_s = push_period_s
        self.clients: set[_Socket] = set()
        self._pools = {"ops": ThreadPoolExecutor(1, thread_name_prefix="dashboard-ops"),
                       "reports": ThreadPoolExecutor(1, thread_name_prefix="dashboard-reports")}
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._thread: Optional[threading.Thread] = None
        self._ready = threading.Event()
        self._error: Optional[BaseException] = None
        web = resources.files("furuta_dashboard") / "web"
        runs_dir.mkdir(parents=True, exist_ok=True)
        args = {"server": self}
        self.app = tornado.web.Application([
            (r"/", tornado.web.RedirectHandler, {"url": "/static/index.html"}),
            (r"/static/(.*)", tornado.web.StaticFileHandler, {"path": str(web)}),
            (r"/vendor/(.*)", tornado.web.StaticFileHandler, {"path": str(vendor_dir)}),
            (r"/runs/(.*)", tornado.web.StaticFileHandler, {"path": str(runs_dir)}),
            (r"/ws", _Socket, args),
            (r"/api/nodes", _Nodes, args),
            (r"/api/params/([A-Za-z0-9_/]+)", _Params, args),
            (r"/api/record", _Record, args),
            (r"/api/scenario", _Scenario, args),
            (r"/api/runs", _Runs, args),
        ])

    async def call(self, fn: Callable, *args, pool: str = "ops") -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._pools[pool], fn, *args)

    def start(self, timeout_s: float = 10.0) -> None:
        """Listen and serve from a thread; raises OSError if the port cannot be had."""
        self._thread = threading.Thread(target=self._serve, name="dashboard-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise OSError(f"the dashboard server did not start in {timeout_s} s")
        if self._error is not None:
            raise self._error

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        try:
            server = HTTPServer(self.app)
            sockets = tornado.netutil.bind_sockets(self.port, self.host)
            server.add_sockets(sockets)
            self.port = sockets[0].getsockname()[1]
        except OSError as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        loop.create_task(self._pusher())
        try:
            loop.run_forever()
        finally:
            server.stop()
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    async def _pusher(self) -> None:
        while True:
            await asyncio.sleep(self.push_period_s())
            if not self.clients:
                self.frame()            # keep the streams' "new" lists short
                continue
            text = _json(self.frame())
            for client in list(self.clients):
                try:
                    client.write_message(text)
                except tornado.websocket.WebSocketClosedError:
                    self.clients.discard(client)

    def stop(self) -> None:
        """Close every page's socket, stop the loop, join the thread."""
        loop = self._loop
        if loop is not None and loop.is_running():
            def close_all() -> None:
                for client in list(self.clients):
                    client.close()
                loop.stop()
            loop.call_soon_threadsafe(close_all)
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        for pool in self._pools.values():
            pool.shutdown(wait=False, cancel_futures=True)
