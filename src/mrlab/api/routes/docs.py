"""`/docs` (Swagger UI), `/redoc` (ReDoc) and `/openapi.json`, behind the read scope like
every route but /health (header, or `?token=` once in a browser: the session cookie).
The UI's scripts and styles are the copies the fastapi-offline package ships, served from
here: the pages work with no internet and load nothing from a CDN."""

from __future__ import annotations

from importlib import resources

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from mrlab.api.deps import PageToken
from mrlab.errors import NotFound

router = APIRouter(include_in_schema=False)
ASSETS = {"swagger-ui-bundle.js": "text/javascript", "swagger-ui.css": "text/css",
          "redoc.standalone.js": "text/javascript", "favicon.png": "image/png"}
ASSET_CACHE = "private, max-age=86400"  # a package's fixed files: revalidated daily


def _asset_bytes(name: str) -> bytes:
    return (resources.files("fastapi_offline") / "static" / name).read_bytes()


@router.get("/openapi.json")
def openapi(request: Request, token: PageToken) -> Response:
    if isinstance(token, RedirectResponse):
        return token
    return JSONResponse(request.app.openapi())


@router.get("/docs")
def swagger(token: PageToken) -> Response:
    if isinstance(token, RedirectResponse):
        return token
    page: HTMLResponse = get_swagger_ui_html(
        openapi_url="/openapi.json", title="mrlab API", swagger_js_url="/docs/assets/swagger-ui-bundle.js",
        swagger_css_url="/docs/assets/swagger-ui.css", swagger_favicon_url="/docs/assets/favicon.png")
    return page


@router.get("/redoc")
def redoc(token: PageToken) -> Response:
    if isinstance(token, RedirectResponse):
        return token
    return get_redoc_html(openapi_url="/openapi.json", title="mrlab API", redoc_js_url="/docs/assets/redoc.standalone.js",
                          redoc_favicon_url="/docs/assets/favicon.png", with_google_fonts=False)


@router.get("/docs/assets/{name}")
def asset(name: str, token: PageToken) -> Response:
    if isinstance(token, RedirectResponse):
        return token
    if name not in ASSETS:
        raise NotFound(f"no documentation asset {name!r}")
    return Response(_asset_bytes(name), media_type=ASSETS[name], headers={"Cache-Control": ASSET_CACHE})
