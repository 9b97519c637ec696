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
    battery_bin_of,
    cost_bin,
    cost_bin_of,
    expert_g,
    expert_tables,
    thesis_as_run_tables,
)
from bnmrta.errors import InputError
from bnmrta.io.tables_file import UnnormalisedTablesWarning, load_tables, save_tables

#: The expert C and D tables as YAML flow text: a table file must give both.
CD = (f"C: {json.dumps(expert_tables().c.tolist())}\n"
      f"D: {json.dumps(expert_tables().d.tolist())}\n")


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
    p.write_text("name: short\nH: {yes: [[[0.8, 0.1], [0.1, 0.0]], [[0, 0], [0, 0]]]}\n" + CD)
    h = load_tables(str(p)).h_for("T1")
    assert h[0, 0, 0].tolist() == pytest.approx([0.8, 0.2])


def test_bad_table_file_is_one_line_naming_the_file(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nF: {T1: {yes: [[0.5, 0.5]]}}\n" + CD)
    with pytest.raises(InputError) as e:
        load_tables(str(p))
    assert str(e.value).startswith(f"{p}: table set 'bad', node F[T1]: shape (1, 2, 2)")
    assert "\n" not in str(e.value)
    p.write_text("name: bad\nG: {k=2: {yes: [[[1.5, 0], [0, 0]], [[0.5, 0.5], [0.5, 0.5]]]}}\n"
                 + CD)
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


@pytest.mark.parametrize(("extra", "message"), [
    ("battery_edges: [2, .nan, 4, 5]", "field battery_edges: needs at least two finite numbers"),
    ("battery_edges: [2, 4, 3, 5]", "field battery_edges: must increase strictly, not "
                                    "[2.0, 4.0, 3.0, 5.0]"),
    ("battery_edges: [3]", "needs at least two finite numbers"),
    ("battery_edges: ['2', 3, 4, 5]", "battery_edges: must be a list of numbers"),
    ("battery_edges: 3", "battery_edges: must be a list of numbers"),
    ("cost_bin_width: '3'", "field cost_bin_width: must be a number, not '3'"),
    ("cost_bin_width: .inf", "field cost_bin_width: must be a positive finite number"),
    ("normalised: 'no'", "field normalised: must be true or false, not 'no'"),
    ("g_rule: 1", "field g_rule: must be 'expert' or null"),
    ("meta: [1]", "field meta: must be a mapping"),
    ("K: {camera: [['0.9', 0.1], [0.001, 0.999]]}", "node K[camera]: not a numeric table "
                                                    "('0.9' is not a number)"),
    ("K: {camera: [[true, false], [0.001, 0.999]]}", "node K[camera]: not a numeric table "
                                                     "(True is not a number)"),
    ("K_failed: [[1e999999, 0], [0, 1]]", "node K[failed], entry [0, 0]: inf is not a "
                                          "probability"),
])
def test_lax_table_fields_are_refused(tmp_path: Path, extra: str, message: str) -> None:
    p = tmp_path / "t.yaml"
    p.write_text("name: t\n" + CD + extra + "\n")
    with pytest.raises(InputError) as e:
        load_tables(str(p))
    assert str(e.value).startswith(f"{p}: table set 't'")
    assert message in str(e.value)


def test_a_table_file_without_c_or_d_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "t.yaml"
    d_only = CD.splitlines()[1]
    p.write_text(f"name: t\n{d_only}\n")
    with pytest.raises(InputError) as e:
        load_tables(str(p))
    assert str(e.value) == (f"{p}: table set 't', node C: missing (P(C | A, B)); a table file "
                            "gives C and D in full (`bnmrta tables expert --out FILE` writes a "
                            "complete set to start from)")
    p.write_text(f"name: t\n{CD.splitlines()[0]}\n")
    with pytest.raises(InputError, match=r"node D: missing \(P\(D \| C\)\)"):
        load_tables(str(p))
    p.write_text(f"name: t\n{CD}")
    assert load_tables(str(p)).name == "t"


def test_unused_k_tables_are_reported_with_a_mission(tmp_path: Path) -> None:
    from bnmrta.core.domain import Mission
    from bnmrta.errors import UnusedTablesWarning
    from bnmrta.io.tables_file import check_tables_for_mission, mission_tables

    k = {"camra": [[0.9, 0.1], [0.001, 0.999]], "laser": [[0.9, 0.1], [0.001, 0.999]],
         "drill": [[0.9, 0.1], [0.001, 0.999]], "arm": [[0.9, 0.1], [0.001, 0.999]]}
    p = tmp_path / "t.yaml"
    p.write_text(f"name: t\n{CD}K: {json.dumps(k)}\n")
    ts = load_tables(str(p))
    assert ts.unused_k_tables(["driving", "camera", "laser"]) == ("camra", "drill")
    m = Mission.model_validate({
        "name": "m", "cpts": str(p), "skills": ["driving", "camera", "laser"],
        "robots": [{"id": "R1", "skills": ["driving", "camera"], "battery": 3,
                    "position": [0, 0]}],
        "tasks": [{"id": "T1", "skills": ["driving", "camera"], "target": [1, 1]}]})
    with pytest.warns(UnusedTablesWarning) as caught:
        check_tables_for_mission(ts, m, str(p))
    assert [str(w.message) for w in caught] == [
        f"{p}: table set 't' has K tables for skills no robot or task of mission 'm' has: "
        "camra, drill (misspelt?)"]
    with pytest.warns(UnusedTablesWarning):
        assert mission_tables(m).name == "t"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_tables_for_mission(expert_tables(), m, "expert")   # built-in skills: no warning


def test_the_plain_bins_are_the_array_bins() -> None:
    """100,000 costs and voltages (bin edges, just beside them, negative, huge, infinite
    voltages, other widths and edges): `cost_bin_of`/`battery_bin_of` equal the array forms."""
    rng = np.random.default_rng(41)
    for width, n_bins in ((3.0, 15), (0.1, 7), (2.5, 40)):
        t = np.concatenate([rng.uniform(-5, width * n_bins * 1.5, 50_000),
                            np.arange(n_bins + 2) * width,
                            np.nextafter(np.arange(n_bins + 2) * width, -1.0), [1e300]])
        want = cost_bin(t, width, n_bins).tolist()
        assert [cost_bin_of(x, width, n_bins) for x in t.tolist()] == want
    for edges in ((2.0, 3.0, 4.0, 5.0), (0.0, 1.5, 100.0)):
        v = np.concatenate([rng.uniform(-1, 7, 50_000), np.array(edges),
                            np.nextafter(np.array(edges), -10.0), [np.inf, -np.inf]])
        want = battery_bin(v, edges).tolist()
        assert [battery_bin_of(x, edges) for x in v.tolist()] == want
