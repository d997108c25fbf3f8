import sqlite3

import pytest

from appliance.store import DATABASE_NAME, MIGRATIONS, SCHEMA_VERSION, SessionStore, StoreError


@pytest.fixture
def store(tmp_path):
    with SessionStore(tmp_path) as s:
        yield s


def test_wal_mode_and_schema_version(store, tmp_path):
    assert store.schema_version == SCHEMA_VERSION
    conn = sqlite3.connect(tmp_path / DATABASE_NAME)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_operator_entry_is_committed_on_return(store, tmp_path):
    session = store.create_session("planing trial", operator="ana")
    entry = store.add_operator_entry("chip_weight", 1.82, "g", operator="ana", session_id=session)
    # A second connection (another process would do the same) sees the row at once.
    other = sqlite3.connect(tmp_path / DATABASE_NAME)
    assert other.execute("SELECT value, unit FROM operator_entries WHERE id = ?", (entry,)).fetchone() == (1.82, "g")


def test_corrections_keep_an_audit_trail(store):
    first = store.add_operator_entry("chip_weight", 1.82, "g", operator="ana")
    second = store.correct_operator_entry(first, "scale was not tared", value=1.62, operator="ben")
    assert [e.value for e in store.current_operator_entries("chip_weight")] == [1.62]
    history = store.operator_entry_history(first)
    assert [(e.id, e.value, e.supersedes_id, e.reason) for e in history] == [
        (first, 1.82, None, ""),
        (second, 1.62, first, "scale was not tared"),
    ]
    with pytest.raises(StoreError, match="already superseded"):
        store.correct_operator_entry(first, "again", value=1.0)
    store.correct_operator_entry(second, "wrong rollout", retract=True)
    assert store.current_operator_entries("chip_weight") == []
    assert len(store.operator_entry_history(second)) == 3


def test_operator_entries_cannot_be_updated_or_deleted(store, tmp_path):
    entry = store.add_operator_entry("chip_weight", 2.0, "g")
    conn = sqlite3.connect(tmp_path / DATABASE_NAME)
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        conn.execute("UPDATE operator_entries SET value = 3 WHERE id = ?", (entry,))
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        conn.execute("DELETE FROM operator_entries WHERE id = ?", (entry,))


def test_entries_need_units_and_reasons(store):
    with pytest.raises(StoreError, match="no unit"):
        store.add_operator_entry("chip_weight", 2.0)
    entry = store.add_operator_entry("chip_weight", 2.0, "g")
    with pytest.raises(StoreError, match="needs a reason"):
        store.correct_operator_entry(entry, "", value=1.0)
    with pytest.raises(StoreError, match="no operator entry 99"):
        store.correct_operator_entry(99, "x")


def test_episodes_policies_rollouts_and_soft_delete(store):
    session = store.create_session("s")
    ep = store.create_episode("demonstration", "/data/recordings/a.mcap", task="planing", board="oak", session_id=session)
    store.finish_episode(ep, "complete", cycles=30000)
    store.label_episode(ep, "good stroke", ["clean", "demo"])
    row = store.get_episode(ep)
    assert (row.status, row.cycles, row.name, row.tags) == ("complete", 30000, "good stroke", ["clean", "demo"])
    policy = store.add_policy({"n_basis": 14, "tau_s": 2.0}, weights=b"\x00\x01", session_id=session)
    assert store.get_policy(policy)["parameters"] == {"n_basis": 14, "tau_s": 2.0}
    assert store.get_policy(policy)["weights"] == b"\x00\x01"
    rollout = store.add_rollout(policy, episode_id=ep, iteration=3, outcome={"cost": 0.4}, cost=0.4)
    store.delete_episode(ep)
    store.delete_rollout(rollout)
    assert store.list_episodes() == [] and store.list_episodes(include_deleted=True)[0].deleted_at
    assert store.list_rollouts(policy) == [] and len(store.list_rollouts(policy, include_deleted=True)) == 1
    with pytest.raises(StoreError, match="already deleted"):
        store.delete_episode(ep)
    with pytest.raises(StoreError, match="kind must be"):
        store.create_episode("teaching", "/x.mcap")


def test_migration_from_v1_keeps_data(tmp_path):
    conn = sqlite3.connect(tmp_path / DATABASE_NAME)
    conn.executescript(MIGRATIONS[0] + "\nPRAGMA user_version = 1;")
    conn.execute(
        "INSERT INTO operator_entries (kind, value, unit, entered_at) VALUES ('chip_weight', 1.5, 'g', '2026-01-01T00:00:00+00:00')"
    )
    conn.commit()
    conn.close()
    with SessionStore(tmp_path) as store:
        assert store.migrated_from == 1 and store.schema_version == SCHEMA_VERSION
        assert [e.value for e in store.current_operator_entries()] == [1.5]  # the v2 view


def test_newer_schema_is_refused(tmp_path):
    conn = sqlite3.connect(tmp_path / DATABASE_NAME)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(StoreError, match="newer than this software"):
        SessionStore(tmp_path)
