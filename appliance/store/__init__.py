"""The session store (appliance/store/session_store.py) and what its callers use by name."""
from appliance.store.backups import BACKUP_DIR, BACKUP_GENERATIONS, damaged_message, list_backups
from appliance.store.connection import utc_now
from appliance.store.episode_paths import RECORDINGS_COMPONENT, stored_path
from appliance.store.episodes import EPISODE_KINDS, EPISODE_STATUSES, FLAG_TAG, EpisodeRow
from appliance.store.errors import StoreDamagedError, StoreError, StoreUnavailableError
from appliance.store.operator_entries import OperatorEntry
from appliance.store.schema import DATABASE_NAME, MIGRATIONS, SCHEMA_VERSION
from appliance.store.session_store import SessionStore

__all__ = [
    "BACKUP_DIR", "BACKUP_GENERATIONS", "DATABASE_NAME", "EPISODE_KINDS", "EPISODE_STATUSES", "FLAG_TAG",
    "MIGRATIONS", "RECORDINGS_COMPONENT", "SCHEMA_VERSION", "EpisodeRow", "OperatorEntry", "SessionStore",
    "StoreDamagedError", "StoreError", "StoreUnavailableError", "damaged_message", "list_backups", "stored_path",
    "utc_now",
]
