"""The HTML report is self-contained and its images decode in a real browser."""

import io
import re
import shutil
import subprocess
import tempfile

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lpv_design.report import Section, Table, render_html, write_report  # noqa: E402


def _png():
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, 0])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _report(tmp_path):
    sections = [Section("Model", ["an <escaped> paragraph"],
                        [Table(["mach", "level"], [[0.6, 1], [0.8, 2]], ["level1", "level2"])],
                        [("step response", _png()), ("mu", _png())], {"gamma": 0.9})]
    return write_report(tmp_path / "report.html", "Test report", sections)


def test_report_is_self_contained(tmp_path):
    text = _report(tmp_path).read_text()
    assert text.count("data:image/png;base64,") == 2
    assert not re.search(r'src="(?!data:)', text)  # nothing loaded from elsewhere
    assert "&lt;escaped&gt;" in text and 'class="level1"' in text


def test_non_png_figure_rejected():
    with pytest.raises(ValueError, match="not a PNG"):
        render_html("x", [Section("s", figures=[("bad", b"GIF89a")])])


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium not installed (.ci/run installs it)")
def test_report_images_decode_in_headless_chromium(tmp_path):
    path = _report(tmp_path)
    profile = tempfile.mkdtemp()
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={profile}", "--virtual-time-budget=5000",
           "--dump-dom", path.as_uri()]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    shutil.rmtree(profile, ignore_errors=True)
    m = re.search(r'data-images-decoded="(\d+)"', out.stdout)
    total = re.search(r'data-images-total="(\d+)"', out.stdout)
    assert m and total, f"report script did not run: {out.stderr[-500:]}"
    assert int(total.group(1)) == 2 and int(m.group(1)) == 2
