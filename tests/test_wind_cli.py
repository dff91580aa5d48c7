"""``crane-pin wind SPEC --points ... -o wind.csv [--plot FILE.png]`` through typer's CliRunner."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from crane_pin.cli import app
from crane_pin.wind import parse_wind_spec


def test_wind_writes_the_field_at_each_point(tmp_path):
    out, png = tmp_path / "wind.csv", tmp_path / "wind.png"
    spec = "kaimal:12:ti=0.15:seed=3:duration=600,gust:0:+4:t0=20"
    res = CliRunner().invoke(app, ["wind", spec, "--points", "0,0,10; 0,5,10;-30,0,10",
                                   "--duration", "60", "--dt", "0.5", "-o", str(out),
                                   "--plot", str(png)])
    assert res.exit_code == 0, res.output
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["t"] + [f"p{i}_wind_{c}" for i in range(3) for c in "xy"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], np.arange(121) * 0.5)
    field = parse_wind_spec(spec)
    upwind = field.velocity_along(data[:, 0], np.tile([-30.0, 0.0, 10.0], (121, 1)))
    np.testing.assert_allclose(data[:, 5:7], upwind, rtol=1e-8, atol=1e-8)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize(("args", "message"), [
    (["--points", "0,0;1,2,3"], "point 0 '0,0' has 2 coordinates"),
    (["--points", "0,0,1;"], "point 1 is empty"),
    (["--points", "0,a,1"], "is not three numbers"),
    (["--points", "0,0,nan"], "not finite"),
    (["--points", "0,0,1", "--dt", "0"], "--dt must be a finite number > 0"),
    (["--points", "0,0,1", "--duration", "-1"], "--duration must be"),
    (["--points", "0,0,1;1,1,1", "--duration", "1e6", "--dt", "0.01"], "~6,000 MB of CSV"),
])
def test_wind_bad_input_exits_2_with_one_line(tmp_path, args, message):
    res = CliRunner().invoke(app, ["wind", "const:5", *args, "-o", str(tmp_path / "w.csv")])
    assert res.exit_code == 2
    assert message in res.output
    assert not (tmp_path / "w.csv").exists()
