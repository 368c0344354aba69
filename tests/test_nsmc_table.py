"""NSMC's hyperparameters and parameter vector are declared once.

- the constructor's keywords and defaults are the rows of ``HYPERPARAMETERS``;
- every row refuses a value of the wrong kind with a ConfigError naming ``nsmc.<row>``
  (a new row is covered without a new test);
- every slot of ``PARAMS`` is packed from a row or by its own rule, every row's slot is
  one of ``PARAMS``, and the packed vector has the length and blocks the kernel's offsets
  give, for 1-4 joints;
- :class:`ParamLayout` packs, reads back and names its slots;
- the C port reads only declared slots and refuses an option it does not read by the
  option's own name.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.layout import ParamLayout, Slot
from nsmc.controllers.nsmc import HYPERPARAMETERS
from nsmc.controllers.nsmc_kernel import (
    PARAM_BLOCKS,
    PARAMS,
    P,
    nsmc_p_offsets,
    param_layout,
)
from nsmc.deploy.c_ports import C_PORTS, slots_read
from nsmc.errors import ConfigError


def test_the_constructor_is_the_table():
    assert NSMC.param_names() == HYPERPARAMETERS.names
    assert NSMC().get_params() == HYPERPARAMETERS.defaults()
    with pytest.raises(TypeError, match="nn1_deadzone"):
        NSMC(nn1_deadzone=0.1)


@pytest.mark.parametrize("row", HYPERPARAMETERS.names)
@pytest.mark.parametrize("bad", ["x", None, {"a": 1}, [[1.0, 2.0], [3.0]]])
def test_every_row_refuses_a_value_of_the_wrong_kind_by_name(row, bad):
    with pytest.raises(ConfigError) as exc:
        NSMC(**{row: bad}).reset(0)
    assert exc.value.field == f"nsmc.{row}"


def test_every_slot_is_packed_from_a_row_or_its_own_rule():
    rows = {r.name for r in HYPERPARAMETERS}
    slots = {sl.name for sl in PARAMS.slots}
    for sl in PARAMS.slots:
        if sl.pack is None:
            assert sl.name in rows, sl.name
    for r in HYPERPARAMETERS:
        for name in (r.slot.split(", ") if r.slot else ()):
            assert name in slots or name in PARAM_BLOCKS, (r.name, name)
    # the slots are consecutive from 0 and end before the blocks
    assert list(PARAMS.starts.values()) == sorted(PARAMS.starts.values())
    assert PARAMS.slot_of("n_joints") == 0 and PARAMS.slot_of("gammas") + 4 == \
        PARAMS.slot_of("boundary_layer")


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_the_packed_vector_has_the_kernels_offsets(m):
    b = np.arange(1.0, m + 1.0) * 0.5
    c = NSMC.for_joints(m, np.arange(1.0, m + 1.0) * 10.0, nn1_step="sliding_rate",
                        gain_backoff=0.5, input_max=(1.0, 2.0), nn1_rate_b=b)
    p = c.reset(0).params_
    o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask, o_kmask, o_rate_b, end = \
        nsmc_p_offsets.py_func(m)
    layout = param_layout(m)
    assert p.size == end == layout.size
    assert layout.offsets[:-1] == [o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask,
                                   o_kmask, o_rate_b]
    v = c.get_params()
    np.testing.assert_array_equal(p[o_umax:o_zmax], v["U_max"])
    np.testing.assert_array_equal(p[o_kmax:o_gmask], np.asarray(v["K_max"]).ravel())
    np.testing.assert_array_equal(p[o_kmask:o_rate_b],
                                  (np.asarray(v["K_min"]) != np.asarray(v["K_max"])).ravel())
    np.testing.assert_array_equal(p[o_rate_b:end], b)
    assert p[P.n_joints] == m and p[P.nn1_rate_gain] == 0.7 and p[P.gain_backoff] == 0.5
    assert not np.any(p[PARAMS.slot_of("nn1_per_joint") + 1:PARAMS.header])  # spare


def test_a_param_layout_packs_reads_back_and_names_its_slots():
    layout = ParamLayout([Slot("a"), Slot("pair", 2), Slot("twice", pack=lambda v: 2 * v["a"])],
                         header=5, blocks=[("w", (2, 2), None)])
    p = layout.pack({"a": 3.0, "pair": [1.0, 2.0], "w": [[1.0, 2.0], [3.0, 4.0]]})
    np.testing.assert_array_equal(p, [3.0, 1.0, 2.0, 6.0, 0.0, 1.0, 2.0, 3.0, 4.0])
    back = layout.unpacked(p)
    assert back["a"] == 3.0 and back["twice"] == 6.0
    np.testing.assert_array_equal(back["pair"], [1.0, 2.0])
    assert layout.index.twice == 3 and layout.macros("X_") == {
        "X_A": 0, "X_PAIR": 1, "X_TWICE": 3, "X_HEADER": 5}
    with pytest.raises(ValueError, match="do not fit"):
        ParamLayout([Slot("a", 4), Slot("b", 2)], header=5)


def test_the_c_port_reads_declared_slots_and_refuses_the_others_by_option():
    read = slots_read("NP_", "nsmc.c.in")
    assert read and read <= set(PARAMS.macros("NP_"))
    port = C_PORTS["nsmc"]
    c = NSMC.recommended().reset(0)
    consts = port.constants(c, c.params_, c.state_)
    assert consts["NP_MU"] == P.mu and consts["NP_GAMMAS"] == P.gammas
    unread = NSMC.recommended(nn1_inputs="desired").reset(0)  # its slot: not in the C file
    assert "NP_NN1_DESIRED_ONLY" not in read
    with pytest.raises(ConfigError) as exc:
        port.constants(unread, unread.params_, unread.state_)
    assert exc.value.field == "nsmc.nn1_inputs" and exc.value.value == "desired"


def test_the_docs_table_has_a_line_per_row():
    lines = HYPERPARAMETERS.markdown()
    assert len(lines) == 2 + len(HYPERPARAMETERS.names)
    for r, line in zip(HYPERPARAMETERS, lines[2:], strict=True):
        assert line.startswith(f"| `{r.name}` |")
