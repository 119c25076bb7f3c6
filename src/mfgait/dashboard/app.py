"""The dashboard's ASGI application (Starlette): the page, its assets and the JSON endpoints.

Every request opens the study file with :meth:`mfgait.study.Study.load` (its own SQLite connection,
so the page may be served by the learn process or by another one) and reads or writes through the
``Study`` API only (the polled documents are built once per change of the study, from the changed trials,
:mod:`mfgait.dashboard.cache`); every write (an operator's answer, a note) is validated by the study, and a
refused one answers 400 with the study's message.

Endpoints
---------
``GET /``                        the page (``static/index.html``); ``/static/...`` its CSS and JS
``GET /api/study``               the study's state (:func:`mfgait.dashboard.state.study_state`)
``GET /api/trials``              the trial table (:func:`mfgait.dashboard.state.trial_rows`)
``GET /api/model``               the real-cost posterior and the recommendation (:mod:`mfgait.dashboard.model`)
``POST /api/predict``            ``{"params"}``: the posterior of the real and sim cost there, and P_real(fall)
``POST /api/operator``           ``{"number", "action", ...}``: an answer for the pending real trial
``POST /api/operator/log``       multipart ``number`` + ``file``: upload the trial's log file (costed, then posted)
``POST /api/trials/{n}/note``    ``{"text"}``: annotate a trial
``POST /api/video``              ``{"number", "params"?}``: start (or poll) the video of the simulated trial
``GET /files/{name}``            a rendered video from the study's output folder

With a token, every request needs it (``Authorization: Bearer T``, or ``?token=T``), else 401.
Every request then passes :mod:`mfgait.dashboard.guard` (``Host``, ``Origin``, the page token and a JSON body
on state-changing requests), so that no other web page can drive the dashboard.
"""

from __future__ import annotations

import contextlib
import hmac
import html
import json
import math
import re
import secrets
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.datastructures import UploadFile
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from mfgait.dashboard import state
from mfgait.dashboard.cache import DocumentCache, EncodedRows, encode
from mfgait.dashboard.guard import guard
from mfgait.dashboard.model import ModelCache, history_key, predict
from mfgait.dashboard.video import VideoJobs, output_dir, video_spec
from mfgait.errors import LogFormatError, MfgaitError, StorageError, TrialStateError
from mfgait.study import Study, StudyInputError, TrialState

STATIC = Path(__file__).parent / "static"
MAX_LOG_BYTES = 20 * 1024 * 1024  # a 100 Hz log of a 13 s trial is about 0.3 MB


class HTTPError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class TokenMiddleware:
    """Pure ASGI middleware: with a token set, a request without it gets 401.

    The token is accepted as ``Authorization: Bearer T``, as ``?token=T`` (the URL that is printed), or as
    the cookie that a ``?token=`` request sets (HttpOnly, SameSite=Strict), so that the page's own assets
    and images load too."""

    COOKIE = "mfgait_token"

    def __init__(self, app: Any, token: str) -> None:
        self.app = app
        self.token = token.encode()

    def _given(self, scope: dict) -> tuple[bytes, bool]:
        from http.cookies import SimpleCookie
        from urllib.parse import parse_qs

        for k, v in scope.get("headers", []):
            if k == b"authorization" and v.lower().startswith(b"bearer "):
                return v[7:].strip(), False
        q = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if q.get("token"):
            return q["token"][0].encode(), True
        for k, v in scope.get("headers", []):
            if k == b"cookie":
                c = SimpleCookie()
                with contextlib.suppress(Exception):
                    c.load(v.decode("latin-1"))
                if self.COOKIE in c:
                    return c[self.COOKIE].value.encode(), False
        return b"", False

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given, from_query = self._given(scope)
        if not hmac.compare_digest(given, self.token):
            resp = JSONResponse({"error": "a token is required (Authorization: Bearer <token> or ?token=)"},
                                status_code=401, headers={"WWW-Authenticate": "Bearer"})
            await resp(scope, receive, send)
            return
        if not from_query:
            await self.app(scope, receive, send)
            return
        cookie = f"{self.COOKIE}={self.token.decode()}; HttpOnly; SameSite=Strict; Path=/".encode("latin-1")

        async def send_with_cookie(message: dict) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", cookie)]}
            await send(message)

        await self.app(scope, receive, send_with_cookie)


class Dashboard:
    """The state shared by the endpoints: the study path, the model cache and the video jobs."""

    def __init__(self, study_path: Path, model_wait: float = 5.0, learner_grace: float = 0.0) -> None:
        self.path = Path(study_path)
        self.models = ModelCache(model_wait, learner_grace)
        self.videos = VideoJobs()
        self.docs = DocumentCache(self.path)
        self._rows = EncodedRows(state.trial_row)
        self._model_bytes: tuple[dict, bytes] | None = None

    @contextlib.contextmanager
    def study(self) -> Iterator[Study]:
        if not self.path.exists():
            raise HTTPError(503, f"{self.path}: the study does not exist yet (it is created by `mfgait learn`)")
        s = Study.load(self.path)
        try:
            yield s
        finally:
            s.close()

    # ------------------------------------------------------------------ reads
    # (built once per change of the study, mfgait.dashboard.cache, and served as the same bytes)
    def _exists(self) -> None:
        if not self.path.exists():
            raise HTTPError(503, f"{self.path}: the study does not exist yet (it is created by `mfgait learn`)")

    def api_study(self, request: Request) -> Response:
        self._exists()
        body = self.docs.get("study", lambda s: encode({k: v for k, v in state.study_state(s).items()
                                                        if k != "now"}))
        now = encode(datetime.now(UTC).isoformat(timespec="seconds"))
        return _json_bytes(b'{"now":' + now + b"," + body[1:])

    def api_trials(self, request: Request) -> Response:
        self._exists()
        return _json_bytes(self.docs.get("trials", lambda s: self._rows(s.trials)))

    def _model(self) -> tuple[dict, Any]:
        self._exists()
        key = self.docs.get("history", history_key)  # once per change of the study
        return self.models.get_for(key, lambda: Study.load(self.path))

    def api_model(self, request: Request) -> Response:
        doc, _ = self._model()
        return _json_bytes(encode(doc) if doc.get("updating") else self._encoded(doc))

    def _encoded(self, doc: dict) -> bytes:
        """The encoded model document, once per document."""
        hit = self._model_bytes
        if hit is not None and hit[0] is doc:
            return hit[1]
        body = encode(doc)
        self._model_bytes = (doc, body)
        return body

    def api_predict(self, request: Request, body: Any) -> dict:
        doc, view = self._model()
        with self.study() as s:
            params = s.validate_params(_field(body, "params"))
            if view is None:
                raise HTTPError(409, f"no model prediction: {doc.get('reason')}")
            return {"params": params, **predict(view, s, params)}

    # ------------------------------------------------------------------ operator
    def _pending_real(self, s: Study, body: Any) -> int:
        number = _field(body, "number")
        if isinstance(number, bool) or not isinstance(number, int):
            raise HTTPError(400, f"'number' must be a trial number, got {number!r}")
        _existing(s, number)
        return number

    def api_operator(self, request: Request, body: Any) -> dict:
        if not isinstance(body, dict):
            raise HTTPError(400, "the body must be a JSON object")
        with self.study() as s:
            number = self._pending_real(s, body)
            answer = {k: v for k, v in body.items() if k != "number"}
            if answer.get("action") == "log":
                preview = self._check_log(s, Path(str(answer.get("path", ""))))
                stored = s.channel.answer(number, answer, by="dashboard")
                return {"stored": stored, "log": preview}
            return {"stored": s.channel.answer(number, answer, by="dashboard")}

    def _check_log(self, s: Study, path: Path) -> dict:
        """Cost the log as the backend will (:func:`mfgait.robot.logcost.cost_of_log_file`): a bad log is a 400."""
        from mfgait.robot.logcost import cost_of_log_file

        if not path.is_file():
            raise HTTPError(400, f"{path}: no such log file")
        plane = str((s.options.get("config") or {}).get("plane", "sagittal"))
        try:
            integral, info = cost_of_log_file(path, plane)
        except (LogFormatError, OSError, UnicodeDecodeError) as exc:
            raise HTTPError(400, f"cannot use this log: {exc}") from None
        if not math.isfinite(integral) or integral < 0:
            raise HTTPError(400, f"the log gives an invalid cost ({integral!r})")
        return {"integral": integral, **info}

    async def api_operator_log(self, request: Request) -> Response:
        form = await request.form(max_files=1, max_fields=4, max_part_size=MAX_LOG_BYTES)
        try:
            upload = form.get("file")
            number_text = form.get("number")
            if not isinstance(upload, UploadFile):
                raise HTTPError(400, "the form needs a 'file' (the trial's log, CSV)")
            try:
                number = int(str(number_text))
            except ValueError:
                raise HTTPError(400, f"'number' must be a trial number, got {number_text!r}") from None
            data = await upload.read(MAX_LOG_BYTES + 1)
            if len(data) > MAX_LOG_BYTES:
                raise HTTPError(400, f"the log is larger than {MAX_LOG_BYTES // (1024 * 1024)} MB")
            name = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(upload.filename or "log.csv").name)[:80]
        finally:
            await form.close()
        from starlette.concurrency import run_in_threadpool

        return await run_in_threadpool(self._store_log, number, name, data)

    def _store_log(self, number: int, name: str, data: bytes) -> Response:
        with self.study() as s:
            t = _existing(s, number)
            if t.state != TrialState.RUNNING or t.source != "real":
                raise HTTPError(400, f"trial {number} is not a pending real trial")
            folder = output_dir(self.path) / "logs"
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"trial-{number}-{time.strftime('%Y%m%d-%H%M%S')}-{name}"
            path.write_bytes(data)
            try:
                preview = self._check_log(s, path)
                stored = s.channel.answer(number, {"action": "log", "path": str(path)}, by="dashboard")
            except BaseException:
                path.unlink(missing_ok=True)
                raise
            return JSONResponse({"stored": stored, "log": preview, "path": str(path)})

    def api_note(self, request: Request, body: Any, number: int) -> dict:
        with self.study() as s:
            _existing(s, number)
            t = s.annotate(number, _field(body, "text"), by="dashboard")
            return state.trial_row(t)

    # ------------------------------------------------------------------ video
    def api_video(self, request: Request, body: Any) -> dict:
        with self.study() as s:
            number = _field(body, "number")
            if isinstance(number, bool) or not isinstance(number, int):
                raise HTTPError(400, f"'number' must be a trial number, got {number!r}")
            t = _existing(s, number)
            params = s.validate_params(body["params"]) if body.get("params") is not None else t.params
            from mfgait.experiment.sim_eval import SIM_STREAM, trial_seed

            spec = video_spec(s.options.get("config") or {}, params, trial_seed(s.seed, SIM_STREAM, number, 0))
        from mfgait.sim.runner import gains_matrix

        gains_matrix(spec["gains"])  # a study of other parameters than gains has no video (ConfigError: 400)
        st = self.videos.status(output_dir(self.path), spec, start=bool(body.get("start", True)))
        if st.get("file"):
            st["url"] = f"files/{st['file']}"
        return st

    def file(self, request: Request, name: str) -> Response:
        if not re.fullmatch(r"sim-[0-9a-f]{16}\.gif", name):
            raise HTTPError(404, "no such file")
        path = output_dir(self.path) / name
        if not path.is_file():
            raise HTTPError(404, "no such file")
        return FileResponse(path, media_type="image/gif")


def _json_bytes(body: bytes) -> Response:
    return Response(body, media_type="application/json", headers={"Cache-Control": "no-store"})


def _field(body: Any, name: str) -> Any:
    if not isinstance(body, dict):
        raise HTTPError(400, "the body must be a JSON object")
    if name not in body:
        raise HTTPError(400, f"the body needs {name!r}")
    return body[name]


def _existing(s: Study, number: int) -> Any:
    if not 0 <= number < len(s.trials):
        raise HTTPError(404, f"no trial number {number} (the study has {len(s.trials)} trials)")
    return s.trial(number)


def _errors(fn: Any, body: bool = False) -> Any:
    """Run an endpoint in the thread pool (with the parsed JSON body when ``body``); user errors become JSON
    with a 4xx/5xx status."""
    from starlette.concurrency import run_in_threadpool

    async def endpoint(request: Request) -> Response:
        try:
            if body:
                try:
                    data = await request.json()
                except (json.JSONDecodeError, UnicodeDecodeError):
                    raise HTTPError(400, "the body is not valid JSON") from None
                result = await run_in_threadpool(fn, request, data, **request.path_params)
            else:
                result = await run_in_threadpool(fn, request, **request.path_params)
        except Exception as exc:  # noqa: BLE001 - mapped to a status below
            return _error_response(exc)
        if isinstance(result, Response):
            return result
        return JSONResponse(result, headers={"Cache-Control": "no-store"})

    return endpoint


def _error_response(exc: Exception) -> Response:
    if isinstance(exc, HTTPError):
        return JSONResponse({"error": exc.message}, status_code=exc.status)
    if isinstance(exc, StudyInputError):
        return JSONResponse({"error": str(exc)}, status_code=400)
    if isinstance(exc, TrialStateError):
        return JSONResponse({"error": str(exc)}, status_code=409)
    if isinstance(exc, StorageError):
        return JSONResponse({"error": str(exc)}, status_code=503)
    if isinstance(exc, MfgaitError):
        return JSONResponse({"error": str(exc)}, status_code=400)
    raise exc


def _async_errors(fn: Any) -> Any:
    async def endpoint(request: Request) -> Response:
        try:
            return await fn(request)
        except Exception as exc:  # noqa: BLE001 - mapped in _error_response
            return _error_response(exc)

    return endpoint


PAGE_TOKEN_META = '<meta name="mfgait-token" content="">'


def create_app(study_path: str | Path, token: str | None = None, host: str = "127.0.0.1",
               page_token: str | None = None, allow_hosts: tuple[str, ...] = (), model_wait: float = 5.0,
               learner_grace: float = 0.0) -> Any:
    """The dashboard of the study at ``study_path`` served on the address ``host`` (an ASGI app).

    With ``token``, every request needs it (:class:`TokenMiddleware`). Every request passes
    :func:`mfgait.dashboard.guard.guard` for ``host`` (and the further names ``allow_hosts``); ``page_token``
    (default: a new random one) is the token state-changing requests carry, embedded in the served page.
    The returned app's ``page_token`` attribute holds it. ``model_wait``: how long a request for the model
    waits for a new history's build (:class:`mfgait.dashboard.model.ModelCache`) before it gets the previous
    one, marked ``updating``; ``learner_grace``: how long a new history's build first waits for a running
    learner's proposal from it (0: no learner attached)."""
    dash = Dashboard(Path(study_path), model_wait, learner_grace)
    page_token = page_token or secrets.token_urlsafe(24)
    page = (STATIC / "index.html").read_text(encoding="utf-8")
    if PAGE_TOKEN_META not in page:
        raise RuntimeError(f"{STATIC / 'index.html'} lacks {PAGE_TOKEN_META}")
    page = page.replace(PAGE_TOKEN_META, f'<meta name="mfgait-token" content="{html.escape(page_token)}">')

    def index(request: Request) -> Response:
        return Response(page, media_type="text/html", headers={"Cache-Control": "no-store"})

    def note(request: Request, body: Any, number: str) -> dict:
        try:
            n = int(number)
        except ValueError:
            raise HTTPError(404, f"no trial {number!r}") from None
        return dash.api_note(request, body, n)

    routes = [
        Route("/", index),
        Route("/api/study", _errors(dash.api_study)),
        Route("/api/trials", _errors(dash.api_trials)),
        Route("/api/model", _errors(dash.api_model)),
        Route("/api/predict", _errors(dash.api_predict, body=True), methods=["POST"]),
        Route("/api/operator", _errors(dash.api_operator, body=True), methods=["POST"]),
        Route("/api/operator/log", _async_errors(dash.api_operator_log), methods=["POST"]),
        Route("/api/trials/{number}/note", _errors(note, body=True), methods=["POST"]),
        Route("/api/video", _errors(dash.api_video, body=True), methods=["POST"]),
        Route("/files/{name}", _errors(dash.file)),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    @contextlib.asynccontextmanager
    async def lifespan(app: Any) -> Any:
        yield
        dash.videos.close()
        dash.docs.close()

    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.dashboard = dash
    guarded = guard(app, host, page_token, token, allow_hosts)
    outer = TokenMiddleware(guarded, token) if token else guarded
    outer.page_token = page_token
    outer.dashboard = dash  # for tests and benchmarks: its document cache and model cache
    return outer
