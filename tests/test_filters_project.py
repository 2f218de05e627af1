"""The project key [design.<loop>] filters (docs/interface.md): read strictly at load time (one
error line naming the file and the entry, CLI exit 2), carried by the specs into design.json and
the report with each section's b, a."""

import json

import numpy as np
import pytest
import scipy.signal as sps

from design.drive.filters import FirmwareFilter
from design.drive.specs import SpeedSpec, TorqueSpec
from jointlab.cli import main
from jointlab.project import load_project
from sysid.errors import ProjectError

PROJECT = """name = "t"
[drive]
gear_ratio = 100
[design.speed]
bandwidth_max_rad_s = 220
gains = {{ k = 0.00312, i = 0.312 }}
{speed_filters}
[design.torque]
settling_time_max_s = 0.7
overshoot_max = 0.6
sample_time_s = {torque_dt}
gains = {{ k = 10, i = 300 }}
filters = [{{ type = "notch", f_hz = 40, depth_db = 10, width_hz = 20 }}]
[design.position]
d_p_range = [0.001, 3]
"""
GOOD = ('filters = [{ type = "notch", f_hz = 300, depth_db = 20, width_hz = 80 }, '
        '{ type = "lowpass", f_hz = 400, order = 3 }]')


def _write(tmp_path, speed_filters=GOOD, torque_dt=0.004):
    p = tmp_path / "project.toml"
    p.write_text(PROJECT.format(speed_filters=speed_filters, torque_dt=torque_dt),
                 encoding="utf-8")
    return p


def test_load_project_keeps_the_filters_and_the_specs_design_them(tmp_path):
    project = load_project(_write(tmp_path))
    table = project.design["speed"]
    assert table["filters"][1] == {"type": "lowpass", "f_hz": 400, "order": 3}
    spec = SpeedSpec.from_table(table)
    assert [f.type for f in spec.filters] == ["notch", "lowpass"]
    assert spec.filters[1].sample_time_s == 1e-3
    b, a = sps.butter(3, 400.0, fs=1000.0)
    assert np.allclose(spec.filters[1].b, b) and np.allclose(spec.filters[1].a, a)
    torque = TorqueSpec.from_table(project.design["torque"])
    assert torque.filters[0].sample_time_s == 4e-3


@pytest.mark.parametrize("speed_filters, message", [
    ('filters = [{ type = "notch", f_hz = 80, depth_db = 20, widht_hz = 10 }]',
     r"\[design.speed\].filters\[0\]: unknown key 'widht_hz' for a notch; did you mean "
     r"'width_hz'\?"),
    ('filters = [{ type = "lowpas", f_hz = 80, order = 2 }]', r"did you mean 'lowpass'\?"),
    ('filters = [{ type = "lowpass", f_hz = 600, order = 2 }]', "below the Nyquist"),
    ('filters = { type = "lowpass", f_hz = 60, order = 2 }', "must be a list of tables"),
])
def test_bad_filters_are_one_line_project_errors(tmp_path, speed_filters, message, capsys):
    p = _write(tmp_path, speed_filters=speed_filters)
    with pytest.raises(ProjectError, match=message) as exc:
        load_project(p)
    assert str(exc.value).startswith(str(p)) and "\n" not in str(exc.value)
    assert main(["design", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert not (tmp_path / "out" / "design.json").exists()


def test_torque_filters_are_checked_at_the_torque_loops_sample_time(tmp_path):
    """A 40 Hz notch is fine at 4 ms (Nyquist 125 Hz) but not at 20 ms (Nyquist 25 Hz)."""
    load_project(_write(tmp_path, torque_dt=0.004))
    with pytest.raises(ProjectError, match=r"\[design.torque\].filters\[0\].*below the Nyquist"):
        load_project(_write(tmp_path, torque_dt=0.02))


def test_position_filters_are_checked_at_the_position_loops_sample_time(tmp_path):
    """[design.position] filters (issue 21): the same strict table; a 20 Hz low-pass is fine
    at the 6 ms position loop (Nyquist 83 Hz), a 100 Hz one is not."""
    from design.drive.specs import PositionSpec

    p = tmp_path / "project.toml"
    head = 'name = "t"\n[drive]\ngear_ratio = 100\n[design.position]\nsample_time_s = 0.006\n'
    p.write_text(head + 'filters = [{ type = "lowpass", f_hz = 20, order = 1 }]\n',
                 encoding="utf-8")
    spec = PositionSpec.from_table(load_project(p).design["position"])
    assert [f.label for f in spec.filters] and spec.filters[0].sample_time_s == 0.006
    assert "filters" in spec.to_dict() and "filters" not in PositionSpec().to_dict()
    p.write_text(head + 'filters = [{ type = "lowpass", f_hz = 100, order = 1 }]\n',
                 encoding="utf-8")
    with pytest.raises(ProjectError, match=r"\[design.position\].filters\[0\].*Nyquist"):
        load_project(p)
    p.write_text(head + 'filters = [{ type = "lowpass", f_hz = 20, order = 1, q = 1 }]\n',
                 encoding="utf-8")
    with pytest.raises(ProjectError, match=r"\[design.position\].filters\[0\]"):
        load_project(p)


@pytest.mark.slow
def test_design_json_and_report_carry_the_filters(tmp_path):
    """jointlab design: the specs in design.json list the filters with b, a; the open loops
    hold their states; the report lists each section's b, a."""
    p = _write(tmp_path)
    out = tmp_path / "out"
    assert main(["design", str(p), "--out", str(out)]) == 0
    d = json.loads((out / "design.json").read_text())
    filters = [FirmwareFilter.from_dict(f) for f in d["speed"]["report"]["spec"]["filters"]]
    assert [f.type for f in filters] == ["notch", "lowpass"]
    assert d["speed"]["report"]["spec"]["filters"][0]["b"] == list(filters[0].b)
    no_filters = SpeedSpec.from_table({})
    assert "filters" not in no_filters.to_dict()
    # PI 1 + notch 2 + low-pass 3 states, delay 1, plant with speed estimate
    assert d["speed"]["open_loop"]["discrete"]["order"] == 1 + 2 + 3 + 1 + (
        d["speed"]["plant"]["order"] + 1)
    assert d["impedance_comparison"] is None
    assert main(["report", str(p), "--out", str(out)]) == 0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Firmware filters of the speed loop" in html
    assert "Firmware filters of the torque loop" in html
    assert f"{filters[0].sections[0].b[1]:.10g}" in html
