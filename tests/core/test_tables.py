"""Table sets: the expert tables, validation errors that name set, node and row, files."""

from __future__ import annotations

import itertools
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from bnmrta.core.tables import (
    TableError,
    TableSet,
    battery_bin,
    cost_bin,
    expert_g,
    expert_tables,
    thesis_as_run_tables,
)
from bnmrta.errors import InputError
from bnmrta.io.tables_file import UnnormalisedTablesWarning, load_tables, save_tables


def test_expert_tables_match_chapter_6() -> None:
    ts = expert_tables()
    assert ts.c[1, 1, 0] == 0.7 and ts.c[3, 0, 0] == 0.001          # Table 6.3
    f = ts.f["*"][..., 0]
    assert f[0].tolist() == [0.9, 0.95, 0.999]                       # Table 6.6
    assert f[14].tolist() == [0.2, 0.25, 0.3]
    assert f[7, 1] == pytest.approx(0.6)
    assert ts.k["driving"][0, 0] == 0.8 and ts.k["camera"][0, 0] == 0.9  # Tables 6.8, 6.13
    assert ts.k_failed[:, 0].tolist() == [0.001, 0.001]              # Table 6.9
    assert ts.h["*"][0, 0, 0, 0] == 0.9 and ts.h["*"][0, 1, 1, 0] == 0.001  # Table 6.11
    g3 = ts.g_for("T1", 3)[..., 0]                                   # Table 6.17
    assert g3[0, 0, 0, 0] == 0.9 and g3[0, 1, 1, 0] == pytest.approx(1e-4)
    assert g3[0, 1, 1, 1] == pytest.approx(1e-5) and g3[1, 1, 0, 1] == 0.5


@pytest.mark.parametrize("k", range(1, 7))
def test_expert_g_generalises_to_k_skills(k: int) -> None:
    g = expert_g(k)
    assert g.shape == (2,) * (k + 2)
    for conds in itertools.product((0, 1), repeat=k):
        bad = sum(conds)
        assert g[(0, *conds, 0)] == pytest.approx(0.9 if bad == 0 else 10.0 ** -(bad + 2))
        assert g[(1, *conds, 0)] == 0.5
    np.testing.assert_allclose(g.sum(axis=-1), 1.0)
    assert expert_tables().g_for("T9", k).shape == g.shape


def test_a_row_that_does_not_sum_to_one_is_named() -> None:
    ts = expert_tables()
    f = ts.f["*"].copy()
    f[4, 2, 1] = 0.5
    with pytest.raises(TableError, match=r"table set 'expert', node F\[\*\], row \[4, 2\]: "
                                         r"sums to 1\.3"):
        ts.with_tables(f={"*": f})


def test_a_value_outside_zero_one_is_named() -> None:
    ts = expert_tables()
    c = ts.c.copy()
    c[2, 1] = [1.2, -0.2]
    with pytest.raises(TableError, match=r"node C, entry \[2, 1, 0\]: 1\.2 is not a "
                                         r"probability"):
        ts.with_tables(c=c)


def test_thesis_as_run_is_unnormalised_and_only_by_name(tmp_path: Path) -> None:
    ts = thesis_as_run_tables()
    assert not ts.normalised
    assert ts.h["*"][0, 0, 1].tolist() == [0.01, 0.09]
    assert ts.h["*"][0, 1, 0].tolist() == [0.01, 0.09]
    with pytest.warns(UnnormalisedTablesWarning):
        load_tables("thesis-as-run")
    p = tmp_path / "t.json"
    p.write_text(json.dumps(ts.to_dict()))
    with pytest.raises(InputError, match="must be normalised"):
        load_tables(str(p))


def test_file_round_trip_and_yes_shorthand(tmp_path: Path) -> None:
    ts = expert_tables()
    for name in ("t.yaml", "t.json"):
        save_tables(ts, tmp_path / name)
        back = load_tables(str(tmp_path / name))
        for node in ("c", "d", "k_failed"):
            np.testing.assert_array_equal(getattr(back, node), getattr(ts, node))
        np.testing.assert_array_equal(back.f["*"], ts.f["*"])
        np.testing.assert_array_equal(back.g["k=2"], ts.g["k=2"])
    p = tmp_path / "short.yaml"
    p.write_text("name: short\nH: {yes: [[[0.8, 0.1], [0.1, 0.0]], [[0, 0], [0, 0]]]}\n")
    h = load_tables(str(p)).h_for("T1")
    assert h[0, 0, 0].tolist() == pytest.approx([0.8, 0.2])


def test_bad_table_file_is_one_line_naming_the_file(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nF: {T1: {yes: [[0.5, 0.5]]}}\n")
    with pytest.raises(InputError) as e:
        load_tables(str(p))
    assert str(e.value).startswith(f"{p}: table set 'bad', node F[T1]: shape (1, 2, 2)")
    assert "\n" not in str(e.value)
    p.write_text("name: bad\nG: {k=2: {yes: [[[1.5, 0], [0, 0]], [[0.5, 0.5], [0.5, 0.5]]]}}\n")
    with pytest.raises(InputError, match=r"node G\[k=2\], entry \[0, 0, 0, 0\]: 1\.5"):
        load_tables(str(p))
    p.write_text("name: bad\nbogus: 1\n")
    with pytest.raises(InputError, match="unknown field 'bogus'"):
        load_tables(str(p))
    with pytest.raises(InputError, match="no table set of that name"):
        load_tables(str(tmp_path / "missing.yaml"))


def test_trained_tables_are_the_printed_ones() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ts = load_tables("thesis-trained")
    assert ts.f_for("T1")[0, 0, 0] == 0.9999990811                    # Table 10.1
    assert ts.f_for("T7")[14, 2, 0] == 0.0011059778                   # Table 10.7
    assert ts.g_for("T7", 2)[0, 1, 0, 0] == 0.001846195281535         # Table 10.8
    assert ts.g_for("T1", 3)[0, 1, 0, 0, 0] == 0.612144892119595      # Table 10.9
    assert ts.h_for("T3")[0, 1, 0, 0] == 0.028478206613453            # Table 10.10


def test_bins() -> None:
    assert cost_bin(np.array([0.0, 2.999, 3.0, 7.07, 41.9, 42.0, 1e9])).tolist() == [
        0, 0, 1, 2, 13, 14, 14]
    assert battery_bin(np.array([2.5, 3.0, 3.3, 4.1, 5.0, 1.0])).tolist() == [0, 1, 1, 2, 2, 0]


def test_tableset_requires_defaults() -> None:
    ts = expert_tables()
    with pytest.raises(TableError, match="no shared"):
        TableSet(name="x", c=ts.c, d=ts.d, f={}, g={}, h=ts.h, k=ts.k, k_failed=ts.k_failed)
