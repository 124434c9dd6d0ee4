"""Round trips: Froude scaling (N = 11) and the measured-run CSV writer/reader."""

import math

import numpy as np
import pytest

from conex_jsb.runfile import QUANTITIES, RunFileError, columns_from_internal, read_run, write_run
from conex_jsb.units import froude_factor, full_to_model, kt_to_fps, model_to_full, to_internal
from helpers import assert_channels_close

KINDS = ["length", "time", "velocity", "angular_rate", "frequency", "mass", "force", "moment", "inertia", "angle",
         "force_ratio"]


@pytest.mark.parametrize("kind", KINDS)
def test_froude_round_trip(kind):
    v = np.array([0.3, 7.0, 123.456])
    assert np.allclose(model_to_full(full_to_model(v, kind, 11), kind, 11), v, rtol=1e-15)


def test_froude_known_values():
    n = 11
    assert full_to_model(16.0, "length", n) == pytest.approx(16.0 / 11)
    # the tunnel's 2-16 m/s are the paper's "15-105 kt" (16 m/s is 103.2 kt; the paper rounds up)
    v_kt = model_to_full(to_internal(16.0, "mps"), "velocity", n) / kt_to_fps(1.0)
    assert v_kt == pytest.approx(16.0 * math.sqrt(11) * 3600 / 1852, rel=1e-12)
    assert 100.0 < v_kt < 105.0
    assert model_to_full(2.0, "frequency", n) == pytest.approx(2.0 / math.sqrt(11))
    assert model_to_full(2400.0 / 11 ** 3, "force", n) == pytest.approx(2400.0)
    assert froude_factor("inertia", n) == 11 ** 5
    assert froude_factor("angle", n) == 1.0


def _synthetic(n=50):
    rng = np.random.default_rng(3)
    vals = {q: rng.normal(size=n) * 10 for q in QUANTITIES}
    vals["t"] = np.arange(n) * 0.01
    return vals


def test_csv_writer_reader_round_trip(tmp_path):
    vals = _synthetic()
    sidecar = {"run": {"description": "round trip", "load": "conex-2k", "scale": 1, "airspeed_kt": 78.0}}
    write_run(tmp_path / "r.csv", columns_from_internal(vals), sidecar)
    run = read_run(tmp_path / "r.csv")
    assert run.sidecar["run"]["airspeed_kt"] == 78.0
    got = {"t": run.t_s, **run.channels}
    assert_channels_close(got, vals, atol=1e-12, rtol=1e-9, what="CSV round trip")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.toml"]  # no temporary files left


def test_model_scale_run_is_froude_scaled(tmp_path):
    (tmp_path / "m.csv").write_text("t_s,airspeed_mps,psi_deg,r_dps,y_cmd_m\n0,2,1,5,0.1\n0.1,2,2,6,0.2\n")
    (tmp_path / "m.toml").write_text('[run]\nload = "conex-2k"\nscale = 11\n')
    run = read_run(tmp_path / "m.csv")
    assert run.t_s[1] == pytest.approx(0.1 * math.sqrt(11))
    assert run.channels["airspeed"][0] == pytest.approx(2 / 0.3048 * math.sqrt(11))
    assert run.channels["psi"][1] == pytest.approx(math.radians(2))
    assert run.channels["r"][0] == pytest.approx(math.radians(5) / math.sqrt(11))
    assert run.channels["y_cmd"][1] == pytest.approx(0.2 / 0.3048 * 11)


@pytest.mark.parametrize("text, expect", [
    ("t_s,phi_deg\n0,1\n0.1,x\n", "row 3, column 2 ('phi_deg'): 'x' is not a number"),
    ("t_s,phi\n0,1\n0.1,2\n", "row 1, column 2: column 'phi' has no allowed unit suffix"),
    ("t_s,phi_lb\n0,1\n0.1,2\n", "unit 'lb' is a force; quantity 'phi' needs a angle"),
    ("t_s,phi_deg\n0,1\n0.1\n", "row 3: 1 fields, the header has 2"),
    ("phi_deg\n1\n2\n", "a time column 't_s' is required"),
    ("t_s,phi_deg\n0,1\n0.1,nan\n", "row 3, column 2 ('phi_deg'): value nan is not finite"),
    ("t_s,phi_deg\n0,1\n\n0.2,3\n", "row 3: 0 fields, the header has 2"),
    ("t_s,phi_deg\n0,1\n0.1,2,3\n0.2,3\n", "row 3: 3 fields, the header has 2"),
])
def test_bad_csv_names_row_column_and_problem(tmp_path, text, expect):
    (tmp_path / "b.csv").write_text(text)
    with pytest.raises(RunFileError) as err:
        read_run(tmp_path / "b.csv")
    assert expect in str(err.value)


def test_parquet_round_trip_equals_the_csv_columns(tmp_path):
    """The same columns written as CSV and as Parquet read back alike (Parquet exactly, CSV to its 10 digits)."""
    cols = columns_from_internal(_synthetic(400))
    sidecar = {"run": {"description": "both formats", "load": "conex-2k", "scale": 1}}
    write_run(tmp_path / "r.csv", cols, sidecar)
    write_run(tmp_path / "r.parquet", cols, sidecar)
    a, b = read_run(tmp_path / "r.csv"), read_run(tmp_path / "r.parquet")
    assert list(b.units.items()) == list(a.units.items())   # the same columns in the same order and units
    assert b.sidecar == a.sidecar and b.channels.keys() == a.channels.keys()
    assert_channels_close({"t": b.t_s, **b.channels}, {"t": a.t_s, **a.channels}, atol=1e-12, rtol=1e-9,
                          what="Parquet vs CSV")
    for name, values in cols.items():   # Parquet keeps float64 as written
        q, _ = name.rpartition("_")[::2]
        got = b.t_s if q == "t" else b.channels[q]
        expect = to_internal(values, name.rpartition("_")[2])
        assert np.array_equal(got, expect), name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.parquet", "r.toml"]


def test_csv_values_print_as_percent_10g(tmp_path):
    """The CSV writer's numbers are what ``'%.10g' % v`` prints (exponents, signs, zeros, powers of ten)."""
    specials = [0.0, -0.0, 1.0, -2.5e-5, 1e-4, 1e-5, 78.0, 0.1, 1e9, 1e10, 123456.789012345, -1e300, 5e-324,
                1.7976931348623157e308, 9.99999999949]
    rng = np.random.default_rng(11)
    values = np.concatenate([specials, rng.normal(size=3000) * 10.0 ** rng.integers(-20, 20, 3000)])
    write_run(tmp_path / "v.csv", {"t_s": np.arange(values.size), "phi_deg": values}, {"run": {"scale": 1}})
    cells = [line.split(",")[1] for line in (tmp_path / "v.csv").read_text().splitlines()[1:]]
    expect = ["%.10g" % v for v in values]
    differ = [(c, e) for c, e in zip(cells, expect) if c != e]
    assert not differ, f"{len(differ)} of {values.size} cells differ from %.10g, e.g. {differ[:3]}"


def test_a_run_file_of_another_kind_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"r\.txt: a run file must end in \.csv or \.parquet"):
        write_run(tmp_path / "r.txt", {"t_s": np.arange(3.0)}, {})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("damage, expect", [
    ("truncated", "not a readable Parquet file"),
    ("text", "not a readable Parquet file"),
    ("string column", "column 2 ('phi_deg'): type string is not a number"),
    ("null", "row 2, column 2 ('phi_deg'): is empty"),
    ("nan", "row 3, column 2 ('phi_deg'): value nan is not finite"),
    ("no unit", "header, column 2: column 'phi' has no allowed unit suffix"),
])
def test_bad_parquet_is_one_line_naming_the_file(tmp_path, damage, expect):
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = tmp_path / "b.parquet"
    good = pa.table({"t_s": [0.0, 0.1, 0.2], "phi_deg": [1.0, 2.0, 3.0]})
    if damage == "truncated":
        pq.write_table(good, path)
        path.write_bytes(path.read_bytes()[:-20])
    elif damage == "text":
        path.write_text("t_s,phi_deg\n0,1\n")
    else:
        table = {"string column": pa.table({"t_s": [0.0, 0.1], "phi_deg": ["a", "b"]}),
                 "null": pa.table({"t_s": [0.0, 0.1, 0.2], "phi_deg": [1.0, None, 3.0]}),
                 "nan": pa.table({"t_s": [0.0, 0.1, 0.2], "phi_deg": [1.0, 2.0, float("nan")]}),
                 "no unit": pa.table({"t_s": [0.0, 0.1], "phi": [1.0, 2.0]})}[damage]
        pq.write_table(table, path)
    with pytest.raises(RunFileError) as err:
        read_run(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and expect in msg and "\n" not in msg, msg
