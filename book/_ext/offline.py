"""Sphinx extension: the book works offline, and a missing file fails its build.

Jupyter Book 1 always loads sphinx-thebe, whose page header declares a CDN address for the thebe
bundle (fetched only when a reader launches live code, which this book does not offer) and, on
some pages twice, which is a script error. :func:`_drop_thebe` removes those scripts.

Sphinx itself checks images, includes and cross-references; it does not look inside raw HTML
(``<iframe src=...>``), nor at the scripts and styles a theme or MyST-NB adds. After the HTML is
written this walks every page and checks each ``src`` (img, iframe, script, video, source) and each
``href`` of ``<link>`` and ``<a>``: a relative path must exist in the output (anchors and query
strings stripped); a network URL is allowed only as a plain ``<a>`` link, which loads nothing
until clicked. Every problem is logged as a warning, so ``--warningiserror`` turns it into a
failed build.
"""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

from sphinx.util import logging

logger = logging.getLogger(__name__)

#: Attributes that make the browser fetch something when the page is shown.
LOADED = {
    ("img", "src"),
    ("iframe", "src"),
    ("script", "src"),
    ("video", "src"),
    ("audio", "src"),
    ("source", "src"),
    ("embed", "src"),
    ("link", "href"),
}


class _References(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, str, str]] = []  # (tag, attribute, value)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value and ((tag, name) in LOADED or (tag == "a" and name == "href")):
                self.found.append((tag, name, value))


def problems(outdir: Path) -> list[str]:
    """Every missing local file and every network load of the site in ``outdir``."""
    out: list[str] = []
    for page in sorted(outdir.rglob("*.html")):
        if "_static" in page.relative_to(outdir).parts:
            continue  # the theme's and MathJax's own files
        parser = _References()
        parser.feed(page.read_text(encoding="utf-8", errors="replace"))
        for tag, attr, value in parser.found:
            url = urlsplit(value)
            where = f"{page.relative_to(outdir)}: <{tag} {attr}={value!r}>"
            if url.scheme in ("http", "https") or value.startswith("//"):
                if (tag, attr) in LOADED:
                    out.append(f"{where} loads from the network")
                continue
            if url.scheme or not url.path:  # mailto:, data:, javascript:, "#anchor"
                continue
            target = (page.parent / unquote(url.path)).resolve()
            if not target.exists():
                out.append(f"{where} points to a missing file")
    return out


def _check(app, exc) -> None:
    if exc is not None or app.builder.format != "html":
        return
    for problem in problems(Path(app.outdir)):
        logger.warning(problem, type="local_files", subtype="missing")


def _drop_thebe(app, pagename, templatename, context, doctree) -> None:
    """Remove sphinx-thebe's scripts (its configuration with the CDN address, and its loader)."""

    def is_thebe(js) -> bool:
        name = str(getattr(js, "filename", "") or "")
        body = str(getattr(js, "attributes", {}).get("body", ""))
        return name.endswith("sphinx-thebe.js") or "THEBE_JS_URL" in body

    if "script_files" in context:
        context["script_files"] = [js for js in context["script_files"] if not is_thebe(js)]


def setup(app):
    app.connect("html-page-context", _drop_thebe)
    app.connect("build-finished", _check)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
