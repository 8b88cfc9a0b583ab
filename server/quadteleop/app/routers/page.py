"""The dashboard page: ``/`` (``web/index.html``), ``/static/{path}`` and ``/vendor/{lib}``.

The page is plain ES modules from ``web/src`` and two npm libraries from ``web/node_modules``
(nipplejs for the joystick, uPlot for the plots), served by the app itself: nothing comes from
a CDN, so the page works on a robot network with no internet.

Example::

    app.include_router(page.router)
    # GET /                     -> web/index.html
    # GET /static/src/main.js   -> web/src/main.js
    # GET /vendor/uplot.js      -> web/node_modules/uplot/dist/uPlot.esm.js
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from quadteleop.app import settings

router = APIRouter(tags=["page"])

#: name under /vendor/ -> (file under web/node_modules, media type)
VENDOR_FILES: dict[str, tuple[str, str]] = {
    "nipplejs.js": ("nipplejs/dist/index.mjs", "text/javascript"),
    "uplot.js": ("uplot/dist/uPlot.esm.js", "text/javascript"),
    "uplot.css": ("uplot/dist/uPlot.min.css", "text/css"),
}

#: media types by suffix for the page's own files (the OS tables differ between systems)
MEDIA_TYPES: dict[str, str] = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".json": "application/json",
    ".md": "text/markdown; charset=utf-8",
    ".ico": "image/x-icon",
}

#: the page's files change with the checkout: the browser revalidates instead of caching stale JS
NO_CACHE = {"Cache-Control": "no-cache"}
#: the page asks for an origin-keyed agent cluster: Chromium then runs the viser iframe (another
#: port of the same host, so the same *site*) in its own renderer process, and its software-WebGL
#: frames no longer stall the page's main thread (input stream, socket, plots)
PAGE_HEADERS = {**NO_CACHE, "Origin-Agent-Cluster": "?1"}


def web_dir() -> Path:
    """The page's folder (``settings.WEB_DIR``, read at call time)."""
    return Path(settings.WEB_DIR).resolve()


def safe_static_path(path: str) -> Path:
    """The file under ``web/`` that ``/static/{path}`` names, or HTTP 404.

    Refused: ``..`` or empty parts, absolute paths, back-slashes, hidden files and anything under
    ``node_modules`` (the libraries are served only through ``/vendor``), and anything that
    resolves (through a symlink) outside ``web/``.
    """
    root = web_dir()
    if not path or "\\" in path or "\x00" in path:
        raise HTTPException(status_code=404, detail="not found")
    parts = PurePosixPath(path).parts
    if (PurePosixPath(path).is_absolute() or any(p in ("..", ".", "") for p in parts)
            or any(p.startswith(".") for p in parts) or "node_modules" in parts):
        raise HTTPException(status_code=404, detail="not found")
    target = (root / Path(*parts)).resolve()
    if not target.is_relative_to(root) or not target.is_file():
        raise HTTPException(status_code=404, detail="not found")
    if "node_modules" in target.relative_to(root).parts:
        raise HTTPException(status_code=404, detail="not found")
    return target


@router.api_route("/", methods=["GET", "HEAD"], include_in_schema=False)
def index() -> FileResponse:
    """The dashboard (``web/index.html``)."""
    page = web_dir() / "index.html"
    if not page.is_file():
        raise HTTPException(status_code=404, detail=f"no page at {page}")
    return FileResponse(page, media_type=MEDIA_TYPES[".html"], headers=PAGE_HEADERS)


@router.get("/static/{path:path}", include_in_schema=False)
def static(path: str) -> FileResponse:
    """A file of the page under ``web/`` (never ``node_modules``, never outside ``web/``)."""
    target = safe_static_path(path)
    media = MEDIA_TYPES.get(target.suffix.lower(), "application/octet-stream")
    return FileResponse(target, media_type=media, headers=NO_CACHE)


@router.get("/vendor/{name}", include_in_schema=False)
def vendor(name: str) -> FileResponse:
    """nipplejs (ESM), uPlot (ESM) and uPlot's stylesheet from ``web/node_modules``."""
    entry = VENDOR_FILES.get(name)
    if entry is None:
        raise HTTPException(status_code=404, detail=f"unknown library {name[:40]!r}")
    rel, media = entry
    target = web_dir() / "node_modules" / rel
    if not target.is_file():
        raise HTTPException(
            status_code=503,
            detail=f"{rel} is missing: run `npm ci` in {web_dir()} (the README's setup)")
    return FileResponse(target, media_type=media, headers={"Cache-Control": "max-age=3600"})
