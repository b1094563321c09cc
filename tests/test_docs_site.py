"""The documentation site, as a reader's browser sees it (headless Chromium).

``make docs`` builds it into ``docs/_build/html`` (``make test`` builds it first). Every
page is opened in Chromium: it renders its main content and every image on it loads; the
search page finds the package's words. Every internal link and image of every page points
at a file that exists, and every ``#anchor`` at an id on that page.
"""

from __future__ import annotations

import json
import re
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "docs" / "_build" / "html"
CHROMIUM = "/usr/bin/chromium"

pytestmark = pytest.mark.skipif(
    not (SITE / "index.html").exists(), reason="build the site first: make docs"
)

#: Pages every build must have.
EXPECTED = [
    "index.html", "conventions.html", "design.html", "simulation.html", "campaigns.html",
    "tuning.html", "api.html", "search.html", "auto_examples/index.html",
    "auto_examples/plot_01_paper_examples.html", "auto_examples/plot_02_your_own_agent.html",
    "auto_examples/plot_03_python_control.html",
    "auto_examples/plot_04_campaign_on_a_cluster.html", "generated/scalesync.simulate.html",
    "generated/scalesync.Agent.html",
]  # fmt: skip


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(str(a["id"]))
        for key in ("href", "src"):
            if a.get(key) and tag in ("a", "img", "link", "script"):
                self.refs.append(str(a[key]))


def _pages() -> list[Path]:
    return sorted(p for p in SITE.rglob("*.html") if "_static" not in p.parts)


def _parse(page: Path) -> _Page:
    parser = _Page()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def test_every_expected_page_is_built():
    missing = [name for name in EXPECTED if not (SITE / name).exists()]
    assert not missing


def test_no_internal_link_or_image_is_broken():
    parsed = {page: _parse(page) for page in _pages()}
    broken = []
    for page, info in parsed.items():
        for ref in info.refs:
            parts = urlsplit(ref)
            if parts.scheme or ref.startswith("//"):
                continue  # external: not this site's to check
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{page.relative_to(SITE)}: {ref}")
            elif parts.fragment and target.suffix == ".html":
                ids = parsed[target].ids if target in parsed else _parse(target).ids
                if parts.fragment not in ids:
                    broken.append(f"{page.relative_to(SITE)}: {ref} (no such anchor)")
    assert not broken, broken[:20]


HARNESS = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>
<script>
const pages = PAGES;
const wait = (ms) => new Promise((r) => setTimeout(r, ms));
function load(url) {
  return new Promise((resolve) => {
    const f = document.createElement("iframe");
    f.width = 1200; f.height = 900;
    f.onload = () => resolve(f);
    f.src = url;
    document.body.appendChild(f);
  });
}
async function check(url) {
  const f = await load(url);
  const doc = f.contentDocument;
  const imgs = Array.from(doc.images);
  for (let k = 0; k < 50 && !imgs.every((i) => i.complete); k++) await wait(100);
  const main = doc.querySelector("main") || doc.body;
  const out = {url: url, text: main.innerText.trim().length,
               broken: imgs.filter((i) => !(i.complete && i.naturalWidth > 0)).map((i) => i.src),
               images: imgs.length};
  f.remove();
  return out;
}
async function search(word) {
  const f = await load("search.html?q=" + word);
  let hits = 0;
  for (let k = 0; k < 100 && hits === 0; k++) {
    await wait(100);
    hits = f.contentDocument.querySelectorAll("#search-results li").length;
  }
  return hits;
}
(async () => {
  const results = [];
  for (const p of pages) results.push(await check(p));
  const hits = await search("synchronization");
  const none = await search("qwxzjvk");
  document.body.setAttribute("data-result", JSON.stringify({pages: results, hits, none}));
})();
</script></body></html>
"""


def test_every_page_renders_in_a_browser_and_search_works(tmp_path):
    assert Path(CHROMIUM).exists(), "Chromium is installed by `make test` (see Makefile)"
    pages = [str(p.relative_to(SITE)) for p in _pages() if p.name != "search.html"]
    harness = SITE / "_check_pages.html"
    harness.write_text(HARNESS.replace("PAGES", json.dumps(pages)))
    try:
        dom = subprocess.run(
            [
                CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                "--allow-file-access-from-files", "--virtual-time-budget=600000",
                f"--user-data-dir={tmp_path / 'chromium'}", "--dump-dom", harness.as_uri(),
            ],
            capture_output=True, text=True, timeout=300, check=True,
        ).stdout  # fmt: skip
    finally:
        harness.unlink()
    match = re.search(r'data-result="([^"]*)"', dom)
    assert match, "the check did not finish in the browser"
    result = json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert len(result["pages"]) == len(pages)
    empty = [r["url"] for r in result["pages"] if r["text"] < 20]
    assert not empty, f"pages with no content: {empty}"
    broken = [(r["url"], r["broken"]) for r in result["pages"] if r["broken"]]
    assert not broken, f"images that did not load: {broken}"
    assert sum(r["images"] for r in result["pages"]) >= 5  # the gallery's figures
    assert result["hits"] > 0 and result["none"] == 0
