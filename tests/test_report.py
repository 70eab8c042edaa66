"""The HTML report is self-contained and its images decode in a real browser."""

import html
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


def decoded_images(path):
    """``(decoded, total)`` images of the HTML file ``path`` in headless Chromium."""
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
    return int(m.group(1)), int(total.group(1))


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium not installed (.ci/run installs it)")
def test_report_images_decode_in_headless_chromium(tmp_path):
    assert decoded_images(_report(tmp_path)) == (2, 2)


# ------------------------------------------------------------- the demo report's pieces
def test_hq_table_gives_each_point_its_steady_error_and_reason(tmp_path, capsys):
    """Real analyze result (PI controller on the paper grid): every non-Level-1 row of the
    report table says why, from the result's misses; every rated row shows q_ss and the
    steady-state error; the μ sentence says which points, frequencies and weights."""
    import json

    from lpv_design.cli import main
    from lpv_design.commands.demo import _hq_table, _steady_text
    from lpv_design.io import write_lft
    from lpv_design.report import mu_basis
    from test_analyze import pi_controller

    kf = tmp_path / "pi.yaml"
    write_lft(kf, pi_controller(), kind="controller", name="pi")
    assert main(["analyze", "--controller", str(kf), "--omega-points", "8", "--dt", "0.01",
                 "--t-end", "3", "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    t = _hq_table(a)
    why = t.header.index("why not Level 1 (value vs Level 1 limit)")
    err = t.header.index("steady error %")
    assert len(t.rows) == 25 and a["misses"]
    for h, row in zip(a["hq"], t.rows):
        assert (row[why] != "") == (h["level"] != 1)
        if h["level"] is not None:
            assert row[err] == pytest.approx(100 * (1 - h["q_ss"]), abs=1e-3)
    first = a["misses"][0]["failed"][0]
    op = ">" if first["bound"] == "max" else "<"
    assert html.escape(f"{first['criterion']} {first['value']:.4g} {op} {first['limit']:.4g} "
                       f"(by {first['amount']:.2g})") in render_html("x", [Section("hq",
                                                                                 tables=[t])])
    assert "Steady-state error" in _steady_text(a)
    assert mu_basis(a["mu_evaluation"]) == ("max over 25 frozen points (the 25 analysis points "
                                            "of f16-paper (the hq grid)), 8 frequencies "
                                            "0.01–1e+04 rad/s, weights "
                                            f"{a['sources']['weights']}")


def test_validator_verdict_is_a_table():
    from lpv_design.report import key_value_table

    text = render_html("x", [Section("v", tables=[key_value_table(
        {"verdict": "OK", "gamma_max": 0.775, "message": "not invalidated"})])])
    assert "<th>item</th><th>value</th>" in text and "<td>0.775</td>" in text
    assert "{" not in text.split("<body>")[1]             # no dict printed
    assert "(none)" in render_html("x", [Section("v", tables=[key_value_table(None)])])


def test_hl20_report_captions_say_what_is_plotted(tmp_path):
    from lpv_design.commands.demo import _report_hl20
    from lpv_design.problems.hl20_figures import CAPTIONS

    figs = {}
    for name in CAPTIONS:
        figs[name] = tmp_path / f"{name}.png"
        figs[name].write_bytes(_png())
    model = {"mach_grid": [0.3, 0.45, 0.6], "order": 9, "blocks": [
        {"name": "mach", "kind": "scheduling", "size": 3}]}
    _report_hl20(tmp_path, {"model": model, "figures": figs})
    text = (tmp_path / "report.html").read_text()
    caps = re.findall(r"<figcaption>(.*?)</figcaption>", text)
    assert caps == [html.escape(CAPTIONS[n]) for n in CAPTIONS]
    for c in caps:
        assert re.search(r"\[[^\]]+\]", c) and not c.startswith("hl20_")   # units, not names
