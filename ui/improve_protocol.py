"""The Improve tab's interface to the appliance's improvement sessions now lives in
appliance/api.py (ui imports appliance, never the other way); these names stay importable here."""
from appliance.api import (ChipEntry, ImprovementApi, ImprovementSession, SessionProgress,  # noqa: F401
                           SessionSummary, supports_improvement)
