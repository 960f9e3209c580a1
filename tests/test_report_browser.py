"""The HTML report in a real browser: headless Chromium loads every image, nothing overflows.

Skipped, with the reason, where no Chromium is installed (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.test_report import built  # noqa: F401  (the report fixture)

CHROMIUM = next(
    (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium on PATH (Debian: apt-get install chromium)"
)

#: Run in the page after load; its verdict lands in the DOM that --dump-dom prints.
PROBE = """
<script>
window.addEventListener("load", () => {
  const imgs = [...document.images];
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const vw = document.documentElement.clientWidth;
  const wide = [...document.querySelectorAll("body *")]
    .filter(e => e.getBoundingClientRect().right > vw + 1)
    .map(e => e.tagName + (e.className ? "." + e.className : ""));
  const res = {images: imgs.length, broken: broken, viewport: vw,
               scroll: document.documentElement.scrollWidth, wide: wide.slice(0, 10)};
  const pre = document.createElement("pre");
  pre.id = "probe"; pre.textContent = JSON.stringify(res);
  document.body.appendChild(pre);
});
</script>
"""


def render(html: Path, width: int, tmp: Path) -> dict:
    page = tmp / f"probe-{width}.html"
    page.write_text(html.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"))
    for f in html.parent.rglob("*.p*"):  # figures next to the report, for relative links
        if f.suffix in (".png", ".pdf") and not (tmp / f.relative_to(html.parent)).exists():
            (tmp / f.relative_to(html.parent)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(f, tmp / f.relative_to(html.parent))
    assert CHROMIUM is not None
    out = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         f"--window-size={width},900", "--virtual-time-budget=10000", "--dump-dom",
         page.as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    m = re.search(r'<pre id="probe">(.*?)</pre>', out, flags=re.S)
    assert m, "the probe did not run:\n" + out[-2000:]
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.slow
@pytest.mark.parametrize("width", [1280, 800])
def test_report_renders_every_image_and_nothing_overflows(built, tmp_path, width):  # noqa: F811
    _, _, html, _ = built
    res = render(html, width, tmp_path)
    assert res["images"] == 2
    assert res["broken"] == []
    assert res["scroll"] <= res["viewport"], res
    assert res["wide"] == [], res
