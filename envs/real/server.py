"""The robot server (docs/design.md §6): protocol v1 (`envs.real.protocol`) over any arm's `ArmDriver`.

To serve a new arm, subclass `ArmDriver` (five methods that talk to its controller) and call
`serve(driver)`. The server adds what every arm needs: the safety limits on every /pose (at most
`max_step` per command, inside the workspace box), a watchdog that holds the pose when no /pose came
for 300 ms, a stop on any driver error (409 / 500 until /reset), one lock around the driver, the
token check, and the cameras (`CameraSource`s, served as JPEG frames and MJPEG streams).
The app is Starlette served by uvicorn; it binds 127.0.0.1 unless it is given a token.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator

import cv2
import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response, StreamingResponse
from starlette.routing import Route

from envs.interfaces import RobotState
from envs.real.protocol import LAYOUT, VERSION, ProtocolError, parse_pose, state_to_json
from envs.real.safety import SafetyError, SafetyLimits, Watchdog

logger = logging.getLogger(__name__)
WATCHDOG_TIMEOUT = 0.3  # seconds without a /pose before the server holds the pose


class ArmDriver(ABC):
    """What a server needs from one arm; the server calls it under one lock, never concurrently."""

    name: str = "arm"
    task: str = ""  # the env id whose scene this arm serves (e.g. "tennis_ball_pnp_v0"): it must be declared
    control_hz: float = 10.0
    realtime: bool = True  # True: the arm moves in real time, the client paces its commands at control_hz
    sim: bool = False  # does `extras()` carry the sim's ground truth?

    @abstractmethod
    def state(self) -> RobotState: ...

    @abstractmethod
    def move(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """Track this TCP target (already safety-limited) for one control period."""

    @abstractmethod
    def gripper(self, closed: bool) -> None: ...

    @abstractmethod
    def reset(self, pos: np.ndarray, mat: np.ndarray, scene_seed: int | None) -> None:
        """Open the gripper and go to the pose (a sim also sets its scene up from `scene_seed`)."""

    @abstractmethod
    def hold(self) -> None:
        """Hold the current pose (the watchdog, /stop and errors call it)."""

    def extras(self) -> dict:
        """Extra fields of the state object (the sim server's `sim` ground truth)."""
        return {}

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release the arm."""


class CameraSource:
    """A camera the server streams: `grab()` returns an RGB frame; frames are taken on a thread at `fps`."""

    def __init__(
        self,
        name: str,
        grab: Callable[[], np.ndarray],
        fps: float = 20.0,
        quality: int = 90,
        release: Callable[[], None] | None = None,
    ):
        """`release` runs on the camera's thread when it stops (a GL context must be freed where it was made)."""
        self.name, self._grab, self.period, self.quality = name, grab, 1.0 / fps, quality
        self._release = release
        self.jpeg: bytes | None = None
        self.stamp = 0.0
        self.frames = 0
        self.error: str | None = None
        self._new = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"camera-{self.name}", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        try:
            self._capture()
        finally:
            if self._release is not None:
                self._release()

    def _capture(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                frame = self._grab()
                ok, buf = cv2.imencode(
                    ".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.quality]
                )
                if not ok:
                    raise RuntimeError("JPEG encoding failed")
            except Exception as err:  # noqa: BLE001 - reported to every reader, not lost in a thread
                self.error = f"{type(err).__name__}: {err}"
                logger.error("camera %s: %s", self.name, self.error)
                return
            with self._new:
                self.jpeg, self.stamp, self.frames = buf.tobytes(), time.time(), self.frames + 1
                self._new.notify_all()
            next_t += self.period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def newest(self, after: int = 0, timeout: float = 2.0) -> tuple[bytes, float, int]:
        """The newest JPEG newer than frame number `after`: (bytes, capture time, frame number)."""
        self.start()
        with self._new:
            if not self._new.wait_for(lambda: self.frames > after or self.error is not None, timeout):
                raise RuntimeError(f"camera {self.name!r}: no frame within {timeout} s")
            if self.error is not None:
                raise RuntimeError(f"camera {self.name!r} failed: {self.error}")
            return self.jpeg, self.stamp, self.frames

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)


class RobotServer:
    """Protocol v1 over a driver: safety, watchdog, stop-on-error, token, cameras (docs/design.md §6)."""

    def __init__(
        self,
        driver: ArmDriver,
        limits: SafetyLimits,
        cameras: dict[str, CameraSource] | None = None,
        token: str | None = None,
        watchdog_timeout: float = WATCHDOG_TIMEOUT,
        extra_routes: list[Route] | None = None,
        lock: threading.RLock | None = None,
    ):
        if not getattr(driver, "task", ""):
            raise ValueError(
                f"driver {type(driver).__name__} declares no task: set its `task` to the env id whose scene it "
                "serves (e.g. 'tennis_ball_pnp_v0'), so a client training another task is refused"
            )
        self.driver, self.limits, self.token = driver, limits, token or None
        self.cameras = dict(cameras or {})
        self.lock = lock or threading.RLock()  # around every driver call (the sim's cameras share it)
        self.stopped, self.error, self.held, self.clipped = False, None, False, False
        self.counts = {"pose": 0, "clipped": 0, "watchdog": 0, "refused": 0}
        self.watchdog = Watchdog(watchdog_timeout, self._on_watchdog)
        routes = [
            Route("/health", self.health, methods=["GET"]),
            Route("/state", self.state, methods=["GET"]),
            Route("/pose", self.pose, methods=["POST"]),
            Route("/gripper", self.gripper, methods=["POST"]),
            Route("/reset", self.reset, methods=["POST"]),
            Route("/stop", self.stop, methods=["POST"]),
            Route("/camera/{name}", self.camera, methods=["GET"]),
            Route("/stream/{name}", self.stream, methods=["GET"]),
            *(extra_routes or []),
        ]
        self.app = Starlette(routes=routes, exception_handlers={404: self._not_found, 405: self._not_found})
        self.app.add_middleware(_TokenMiddleware, server=self)

    # ------------------------------------------------------------ helpers
    async def _not_found(self, request: Request, exc) -> JSONResponse:
        """An unknown route (or method) answers the protocol's JSON error, not a text page."""
        status = getattr(exc, "status_code", 404)
        return self._error(status, f"no route {request.method} {request.url.path} (protocol v{VERSION})")

    def _on_watchdog(self) -> None:
        with self.lock:
            if self.held or self.stopped:
                return
            try:
                self.driver.hold()
            except Exception as err:  # noqa: BLE001
                self._fail(err)
                return
            self.held = True
            self.counts["watchdog"] += 1
            logger.warning("no /pose for %.0f ms: holding the pose", 1000 * self.watchdog.timeout)

    def _fail(self, err: BaseException) -> None:
        """A driver error: stop the robot (best effort) and refuse motion until /reset."""
        self.error = f"{type(err).__name__}: {err}"
        self.stopped = True
        logger.error("robot error, stopped: %s", self.error)
        try:
            self.driver.hold()
        except Exception:  # noqa: BLE001 - the arm is already failing; the first error is the one to report
            logger.exception("hold after the error failed too")

    def _state(self) -> dict:
        s = self.driver.state()
        extra = {"held": self.held, "stopped": self.stopped, "clipped": self.clipped, **self.driver.extras()}
        return state_to_json(s, **extra)

    @staticmethod
    def _error(status: int, message: str) -> JSONResponse:
        return JSONResponse({"protocol": VERSION, "error": message}, status_code=status)

    async def _body(self, request: Request) -> dict:
        try:
            body = await request.json()
        except ValueError as err:
            raise ProtocolError(f"the body is not JSON: {err}") from err
        if not isinstance(body, dict):
            raise ProtocolError("the body must be a JSON object")
        return body

    def _run(self, fn: Callable[[], None], motion: bool) -> JSONResponse:
        with self.lock:
            if motion and self.stopped:
                self.counts["refused"] += 1
                why = f" after an error ({self.error})" if self.error else ""
                return self._error(409, f"the robot is stopped{why}: POST /reset first")
            try:
                fn()
                return JSONResponse(self._state())
            except (ProtocolError, SafetyError) as err:
                return self._error(400, str(err))
            except Exception as err:  # noqa: BLE001 - any driver failure stops the robot
                self._fail(err)
                return self._error(500, self.error)

    # ------------------------------------------------------------ endpoints
    async def health(self, request: Request) -> JSONResponse:
        d = self.driver
        return JSONResponse(
            {
                "protocol": VERSION,
                "robot": d.name,
                "task": d.task,
                "layout": LAYOUT,
                "control_hz": d.control_hz,
                "realtime": d.realtime,
                "sim": d.sim,
                "cameras": sorted(self.cameras),
                "workspace": {"low": list(self.limits.workspace_low), "high": list(self.limits.workspace_high)},
                "status": "error" if self.error else "stopped" if self.stopped else "ok",
                "error": self.error,
                "counts": dict(self.counts),
                "watchdog_reaction_s": list(self.watchdog.reaction_s[-20:]),
            }
        )

    def state(self, request: Request) -> JSONResponse:
        return self._run(lambda: None, motion=False)

    async def pose(self, request: Request) -> JSONResponse:
        try:
            pos, mat = parse_pose(await self._body(request))
        except ProtocolError as err:
            return self._error(400, str(err))

        def move() -> None:
            now = self.driver.state()
            target_pos, target_mat, clipped = self.limits.limit_pose(now.tcp_pos, now.tcp_mat, pos, mat)
            self.driver.move(target_pos, target_mat)
            self.clipped, self.held = clipped, False
            self.counts["pose"] += 1
            self.counts["clipped"] += int(clipped)
            self.watchdog.kick()

        return await _in_thread(self._run, move, True)

    async def gripper(self, request: Request) -> JSONResponse:
        try:
            body = await self._body(request)
            if not isinstance(body.get("closed"), bool):
                raise ProtocolError("field 'closed' must be true or false")
        except ProtocolError as err:
            return self._error(400, str(err))
        return await _in_thread(self._run, lambda: self.driver.gripper(body["closed"]), True)

    async def reset(self, request: Request) -> JSONResponse:
        try:
            body = await self._body(request)
            pos, mat = parse_pose(body)
            seed = body.get("scene_seed")
            if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
                raise ProtocolError(f"scene_seed must be null or an int >= 0, got {seed!r}")
            self.limits.limit_pose(pos, mat, pos, mat)  # a malformed orientation is refused here
            low, high = np.asarray(self.limits.workspace_low), np.asarray(self.limits.workspace_high)
            if not (np.all(pos >= low) and np.all(pos <= high)):
                raise ProtocolError(f"reset pose {pos.tolist()} is outside the workspace box")
        except (ProtocolError, SafetyError) as err:
            return self._error(400, str(err))

        def do_reset() -> None:
            self.driver.reset(pos, mat, seed)
            self.stopped, self.error, self.held, self.clipped = False, None, False, False

        return await _in_thread(self._run, do_reset, False)

    def stop(self, request: Request) -> JSONResponse:
        def do_stop() -> None:
            self.driver.hold()
            self.stopped = True

        return self._run(do_stop, False)

    def _camera_source(self, request: Request) -> CameraSource | JSONResponse:
        name = request.path_params["name"].removesuffix(".mjpg").removesuffix(".jpg")
        if name not in self.cameras:
            return self._error(404, f"no camera {name!r}; this server has {sorted(self.cameras)}")
        return self.cameras[name]

    def camera(self, request: Request) -> Response:
        cam = self._camera_source(request)
        if isinstance(cam, JSONResponse):
            return cam
        try:
            jpeg, stamp, _ = cam.newest()
        except RuntimeError as err:
            return self._error(503, str(err))
        return Response(jpeg, media_type="image/jpeg", headers={"X-Frame-Time": f"{stamp:.6f}"})

    def stream(self, request: Request) -> Response:
        cam = self._camera_source(request)
        if isinstance(cam, JSONResponse):
            return cam

        def frames() -> Iterator[bytes]:
            seen = 0
            while True:
                try:
                    jpeg, stamp, seen = cam.newest(after=seen)
                except RuntimeError:
                    return
                yield (
                    b"--frame\r\nContent-Type: image/jpeg\r\n"
                    + f"Content-Length: {len(jpeg)}\r\nX-Frame-Time: {stamp:.6f}\r\n\r\n".encode()
                    + jpeg
                    + b"\r\n"
                )

        return StreamingResponse(frames(), media_type="multipart/x-mixed-replace; boundary=frame")

    def close(self) -> None:
        self.watchdog.close()
        for cam in self.cameras.values():
            cam.close()
        with self.lock:
            self.driver.close()


async def _in_thread(fn, *args):
    """Run a blocking driver call off the event loop (the camera streams keep flowing meanwhile)."""
    from starlette.concurrency import run_in_threadpool

    return await run_in_threadpool(fn, *args)


class _TokenMiddleware:
    """Refuse every request without the server's token (when it has one) with 401."""

    def __init__(self, app, server: RobotServer):
        self.app, self.server = app, server

    async def __call__(self, scope, receive, send):
        token = self.server.token
        if scope["type"] == "http" and token:
            headers = dict(scope.get("headers") or [])
            given = headers.get(b"authorization", b"").decode("latin-1")
            if not hmac.compare_digest(given, f"Bearer {token}"):
                self.server.counts["refused"] += 1
                response = JSONResponse({"protocol": VERSION, "error": "missing or wrong token"}, status_code=401)
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


def check_bind(host: str, token: str | None) -> None:
    """Loopback needs no token; any other address does (docs/design.md §6)."""
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback and not token:
        raise ValueError(
            f"refusing to bind {host!r} without a token: anyone who can reach it could move the robot. "
            "Pass --token (or HARC_ROBOT_TOKEN), or bind 127.0.0.1"
        )


class ServerThread:
    """A `RobotServer` under uvicorn on a background thread (tests, benchmarks, `serve`)."""

    def __init__(self, server: RobotServer, host: str = "127.0.0.1", port: int = 0):
        import socket

        import uvicorn

        check_bind(host, server.token)
        self.server = server
        self._sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # accepted connections inherit it: a response's header and body writes must not wait on a delayed ACK
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.bind((host, port))
        self.host, self.port = host, self._sock.getsockname()[1]
        config = uvicorn.Config(server.app, log_level="warning", access_log=False, lifespan="off")
        self._uvicorn = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._uvicorn.run, kwargs={"sockets": [self._sock]}, daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def start(self, timeout: float = 10.0) -> ServerThread:
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not self._uvicorn.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise RuntimeError(f"the robot server did not start on {self.url}")
            time.sleep(0.01)
        return self

    def stop(self) -> None:
        self._uvicorn.should_exit = True
        self._thread.join(timeout=5)
        self._sock.close()
        self.server.close()

    def __enter__(self) -> ServerThread:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
