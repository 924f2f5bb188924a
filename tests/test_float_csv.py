"""runner.common.float_csv: the fast CSV spelling is ``repr``'s, byte for byte.

The truth is ``repr`` itself (``repr_rows``, one line per row): every table below is written
both ways and compared as bytes, over random bit patterns (every exponent, subnormals), decimal
values on both sides of each notation edge, and the rows a co-simulation writes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from runner.common import float_csv
from runner.cosim import results


def _truth(data: np.ndarray) -> bytes:
    return float_csv.repr_rows(data.tolist()).encode()


def _random_bits(rng: np.random.Generator, shape) -> np.ndarray:
    data = rng.integers(0, 2 ** 64, size=shape, dtype=np.uint64).view(np.float64).copy()
    data[~np.isfinite(data)] = 0.5
    return data


def test_random_bit_patterns_are_spelled_as_repr():
    """400,000 doubles from uniform bit patterns: every exponent and sign, subnormals included."""
    rng = np.random.default_rng(20261215)
    for _ in range(4):
        data = _random_bits(rng, (4000, 25))
        assert float_csv.csv_rows(data, fast=True) == _truth(data)


def test_values_at_the_notation_edges_are_spelled_as_repr():
    """Decimal values of 1-17 digits at exponents -12..20 (positional / scientific switch at 1e-4
    and 1e16, the exponent -5 range orjson writes positionally, one-digit exponents), their
    neighbours one ulp away, and numbers with four zeros after their point (10.00001)."""
    rng = np.random.default_rng(7)
    exponents = np.repeat(np.arange(-12, 21), 300)
    mantissas = np.array([round(m, int(k)) for m, k in zip(rng.uniform(1.0, 10.0, exponents.size),
                                                           rng.integers(0, 17, exponents.size))])
    values = np.sign(rng.uniform(-1, 1, exponents.size)) * mantissas * 10.0 ** exponents
    values = np.concatenate([values, np.nextafter(values, np.inf), np.nextafter(values, -np.inf),
                             np.array([10.00001, -100.00002, 1e-4, 1e-5, 1e16, 1e-7, 9.5e-8]),
                             10.0 ** np.arange(-8, 0) + 1.0])
    data = values[: values.size // 10 * 10].reshape(-1, 10)
    assert float_csv.csv_rows(data, fast=True) == _truth(data)
    assert b"0.0000" not in float_csv.csv_rows(np.array([[1.5e-05, -2e-05]]), fast=True)


def test_the_probe_agrees_and_a_table_in_any_shape_matches():
    probe = np.array(float_csv.PROBE)
    assert float_csv.orjson_agrees()
    for table in (probe[None, :], probe[:, None], probe[:36].reshape(6, 6), np.zeros((0, 3))):
        assert float_csv.csv_rows(table) == _truth(table)
    with pytest.raises(ValueError, match="2-D"):
        float_csv.csv_rows(probe)
    whole = np.arange(6).reshape(3, 2)                          # an integer table is written as floats
    assert float_csv.csv_rows(whole) == float_csv.csv_rows(whole, fast=False) == b"0.0,1.0\n2.0,3.0\n4.0,5.0\n"


def test_non_finite_values_take_repr_and_are_spelled_nan_and_inf():
    data = np.array([[0.0, 1.0, math.nan], [0.1, -math.inf, math.inf]])
    assert float_csv.csv_rows(data) == b"0.0,1.0,nan\n0.1,-inf,inf\n"
    assert b"null" in float_csv.csv_rows(data, fast=True)       # what orjson alone would write


def test_an_orjson_that_spells_otherwise_is_not_used_and_says_so(monkeypatch, capsys):
    """An orjson whose spelling of PROBE differs (older ones wrote 1e16 for 1e+16): every table
    is written with repr, and one stderr line names the reason, once."""
    import orjson
    real = orjson.dumps
    monkeypatch.setattr(orjson, "dumps", lambda obj, option=None: real(obj, option=option).replace(b"e+", b"e"))
    monkeypatch.setattr(float_csv, "_CHECKED", [])
    data = np.array([[1e16, 2.0], [0.1, 1e300]])
    assert float_csv.csv_rows(data) == b"1e+16,2.0\n0.1,1e+300\n"
    assert float_csv.csv_rows(data) == _truth(data)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "spells floats unlike repr" in err


def test_result_csv_bytes_equal_the_row_writer(tmp_path):
    """results.csv_bytes (write_csv, write_result) against write_csv_rows (libcosim's, repr per
    row) on a co-simulation's own rows: Scenario 1, proposed, in process."""
    import io

    from auvtf.closed_loop import simulate
    from auvtf.scenario import paper_scenario
    columns = simulate(paper_scenario(1), "proposed")
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    text = io.StringIO()
    results.write_csv_rows(text, names, data.tolist())
    assert results.csv_bytes(names, data) == text.getvalue().encode()
    results.write_csv(tmp_path / "r.csv", names, data)
    assert (tmp_path / "r.csv").read_bytes() == text.getvalue().encode()
