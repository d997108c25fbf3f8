"""The trial tables' schema 2: a target rollout's outcome may come from the emulator, and a
version-1 database (sources simulation / operator only) is migrated with its rows."""
import sqlite3

import numpy as np
import pytest

from appliance.store import DATABASE_NAME, SessionStore
from appliance.trials import trial_store
from appliance.trials.trial_store import TrialStore, TrialStoreError


def _version_1_database(data_dir):
    with SessionStore(data_dir):
        pass
    conn = sqlite3.connect(data_dir / DATABASE_NAME)
    conn.executescript(trial_store._SCHEMA.replace(trial_store._SOURCE_CHECK, trial_store._SOURCE_CHECK_V1))
    conn.execute("INSERT INTO trial_schema (version) VALUES (1)")
    conn.commit()
    conn.close()
    with pytest.raises(sqlite3.IntegrityError):  # what version 1 refused
        with sqlite3.connect(data_dir / DATABASE_NAME) as raw:
            raw.execute("INSERT INTO trial_runs (kind, task, settings_json, created_at) VALUES ('t', 't', '{}', 'x')")
            raw.execute("INSERT INTO trial_rollouts (trial_id, seq, phase, parameter_json, environment, seed, weights, "
                        "weights_sha256, reward, success, source, created_at) VALUES (1, 0, 'p', '37', 1, 0, x'00', "
                        "'h', 0, 0, 'emulator', 'x')")


def test_a_version_1_database_is_migrated_keeping_its_rollouts(tmp_path):
    _version_1_database(tmp_path)
    with TrialStore(tmp_path) as store:    # opening it migrates the tables
        trial = store.create_trial("transfer", "ball-in-a-cup", {"seed": 1})
    with sqlite3.connect(tmp_path / DATABASE_NAME) as raw:
        assert raw.execute("SELECT version FROM trial_schema").fetchone()[0] == 2
    with TrialStore(tmp_path) as store:
        store.add_rollout(trial.id, 0, "target walk", 37.0, 1, None, 5, np.ones((2, 20)), 0.0, False,
                          {"refused": "motion refused"}, "emulator")
        store.add_rollout(trial.id, 1, "target walk", 37.0, 1, None, 6, np.ones((2, 20)), 1.0, True, {}, "operator")
        with pytest.raises(TrialStoreError):
            store.add_rollout(trial.id, 2, "target walk", 37.0, 1, None, 7, np.ones((2, 20)), 1.0, True, {}, "guess")
        rollouts = store.rollouts(trial.id)
    assert [(r.seq, r.source) for r in rollouts] == [(0, "emulator"), (1, "operator")]


def test_rows_of_version_1_survive_the_migration(tmp_path):
    _version_1_database(tmp_path)
    with sqlite3.connect(tmp_path / DATABASE_NAME) as raw:
        raw.execute("INSERT INTO trial_runs (kind, task, settings_json, created_at) VALUES ('transfer', "
                    "'ball-in-a-cup', '{}', 'x')")
        raw.execute("INSERT INTO trial_rollouts (trial_id, seq, phase, parameter_json, environment, seed, weights, "
                    "weights_sha256, reward, success, source, created_at) VALUES (1, 0, 'target walk', '37.0', 1, 0, "
                    "?, 'h', 0.5, 1, 'operator', 'x')", (np.ones(40).tobytes(),))
    with TrialStore(tmp_path) as store:
        (row,) = store.rollouts(1)
    assert (row.seq, row.reward, row.success, row.source) == (0, 0.5, True, "operator")
