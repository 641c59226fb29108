"""Test-wide settings: offline, offscreen, quiet trackers."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")


import pytest  # noqa: E402
import torch  # noqa: E402

_DEFAULT_THREADS = torch.get_num_threads()


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """CLIs called in-process may set torch's thread count (ramp-lite sets 1); later tests
    (e.g. exact resume, compared against a subprocess) need the default back."""
    yield
    if torch.get_num_threads() != _DEFAULT_THREADS:
        torch.set_num_threads(_DEFAULT_THREADS)


# --- a headless browser for the HTML reports ------------------------------------------------

_PROBE = """<script>
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var boxes = Array.prototype.slice.call(document.querySelectorAll('div.scroll'));
  var result = {
    scroll_width: document.documentElement.scrollWidth, window_width: window.innerWidth, images: images.length,
    broken: images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                  .map(function (i) { return i.getAttribute('src'); }),
    tables: boxes.length,
    scrolled_tables: boxes.filter(function (b) { return b.scrollWidth > b.clientWidth; })
                          .map(function (b) { return b.textContent.trim().slice(0, 40); })
  };
  var out = document.createElement('pre');
  out.id = 'gcmp-probe'; out.style.display = 'none'; out.textContent = JSON.stringify(result);
  document.body.appendChild(out);
});
</script>"""


@pytest.fixture(scope="session")
def browser():
    """`measure(page, width)`: load an HTML file in headless Chromium at `width` px and return its
    layout after load: document scroll width, window width, images (and those that did not load),
    and the tables whose scroll box overflows. Skips when Chromium is not installed."""
    import html
    import json
    import re
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    binary = next((shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None)
    if binary is None:
        pytest.skip("chromium is not installed (setup.sh installs Debian's chromium for the report browser test)")

    def measure(page: Path, width: int) -> dict:
        probe = page.with_name(f".{page.stem}.probe.html")  # beside the page, so its images resolve
        probe.write_text(page.read_text().replace("</body>", _PROBE + "</body>"))
        try:
            with tempfile.TemporaryDirectory() as profile:
                proc = subprocess.run(
                    [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     f"--user-data-dir={profile}", f"--window-size={width},900", "--virtual-time-budget=10000",
                     "--dump-dom", probe.as_uri()],
                    capture_output=True, text=True, timeout=180)
        finally:
            probe.unlink()
        found = re.search(r'<pre id="gcmp-probe"[^>]*>(.*?)</pre>', proc.stdout, re.S)
        assert found, f"chromium did not run the probe (exit {proc.returncode}): {proc.stderr[-2000:]}"
        return json.loads(html.unescape(found.group(1)))

    return measure
