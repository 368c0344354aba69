"""MCAP logs (nsmc.deploy.mcap_log): a result written as MCAP and read back.

Contract checked here:

* a ``simulate`` result with a sensor model (measured != true state) round-trips: every
  array of the result equals the one read back, times to the nanosecond; the topics are
  the documented ones, one message per sample; the parameters are in the metadata;
* what JSON cannot hold (NaN, inf) is written as null and read back as NaN;
* the file is one an independent reader accepts: ``mcap``'s summary counts the
  messages per channel, and every channel has a JSON Schema;
* ``nsmc mcap RUN.npz --out FILE`` converts a saved run; a missing run is one line,
  exit 2.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

pytest.importorskip("mcap", reason="the mcap extra (pip install nsmc[mcap])")

from mcap.reader import make_reader  # noqa: E402

from nsmc.cli import main  # noqa: E402
from nsmc.deploy.mcap_log import read_mcap, write_mcap  # noqa: E402
from nsmc.scenario.config import load_config  # noqa: E402

CONFIG = """\
[plant]
kind = "two_link"
[controller]
kind = "nsmc_recommended"
[reference]
kind = "paper"
[sim]
Ts = 0.002
substeps = 4
noise_q = 1e-4
velocity_estimator = "backward_difference"
noise_seed = 3
[run]
duration = 0.4
initial_error = [0.1, 0.1]
"""


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "noisy.toml"
    path.write_text(CONFIG)
    return load_config(path).simulate()


def test_a_simulated_run_round_trips(result, tmp_path):
    assert not np.array_equal(result.q, result.q_meas)  # the sensor model acted
    path = write_mcap(result, tmp_path / "run.mcap")
    log = read_mcap(path)
    topics = log["topics"]
    assert set(topics) == {"/joint_states", "/joint_states_true", "/joint_reference",
                           "/joint_commands", "/controller/diagnostics"}
    n = result.t.size
    for topic in topics.values():
        assert topic["t"].size == n
        assert np.max(np.abs(topic["t"] - result.t)) <= 0.5e-9
        assert topic["name"] == list(result.params["joint_names"]) and len(topic["name"]) == 2
    assert np.array_equal(topics["/joint_states"]["position"], result.q_meas)
    assert np.array_equal(topics["/joint_states"]["velocity"], result.dq_meas)
    assert np.array_equal(topics["/joint_states"]["effort"], result.u)
    assert np.array_equal(topics["/joint_states_true"]["position"], result.q)
    assert np.array_equal(topics["/joint_states_true"]["velocity"], result.dq)
    assert np.array_equal(topics["/joint_reference"]["position"], result.q_d)
    assert np.array_equal(topics["/joint_reference"]["velocity"], result.dq_d)
    assert np.array_equal(topics["/joint_reference"]["acceleration"], result.ddq_d)
    assert np.array_equal(topics["/joint_commands"]["effort"], result.u)
    diag = topics["/controller/diagnostics"]
    for key in ("S", "U_eq", "U_c"):
        assert np.array_equal(diag[key], np.asarray(result.diagnostics[key]).reshape(n, -1))
    params = json.loads(log["metadata"]["nsmc.params"]["params"])
    assert params["controller"]["kind"] == result.params["controller"]["kind"]


def test_non_finite_numbers_are_null_and_read_back_as_nan(result, tmp_path):
    u = result.u.copy()
    u[3, 1] = np.nan
    u[4, 0] = np.inf
    bad = dataclasses.replace(result, u=u)
    log = read_mcap(write_mcap(bad, tmp_path / "nan.mcap"))
    back = log["topics"]["/joint_commands"]["effort"]
    assert np.isnan(back[3, 1]) and np.isnan(back[4, 0])
    ok = np.isfinite(u)
    assert np.array_equal(back[ok], u[ok])


def test_an_independent_reader_sees_the_channels_and_counts(result, tmp_path):
    path = write_mcap(result, tmp_path / "run.mcap")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    counts = {summary.channels[cid].topic: c
              for cid, c in summary.statistics.channel_message_counts.items()}
    assert counts == dict.fromkeys(counts, result.t.size) and len(counts) == 5
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        assert json.loads(schema.data)["type"] == "object"


def test_the_command_converts_a_saved_run(result, tmp_path, capsys):
    npz = result.save(tmp_path / "runs" / "noisy.npz")
    out = tmp_path / "noisy.mcap"
    assert main(["mcap", str(npz), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert np.array_equal(read_mcap(out)["topics"]["/joint_states"]["position"], result.q_meas)
    assert main(["mcap", str(tmp_path / "missing.npz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.npz" in err[0], err
