"""Dated calibration files (JSON) that recordings reference by file name.

One file per accepted fit, ``<directory>/ft_calibration_YYYYmmddTHHMMSSZ.json``
(UTC; a ``_2``, ``_3`` ... suffix if that second is taken), never
overwritten. Units: kg, m, N, N*m, m/s^2; frames as 4x4 row lists (see
:mod:`calibration.frames` for their meaning).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass, replace
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import CalibrationFileError, FitQualityError, FrameError
from calibration.frames import WristFrames
from calibration.tool_load import QualityLimits, ToolLoad, fit_quality_problems

FILE_FORMAT = "skill-appliance/ft-calibration"
FORMAT_VERSION = 1
FILE_PREFIX = "ft_calibration_"
_DISTRIBUTION = "skill-appliance"


@dataclass(frozen=True)
class CalibrationRecord:
    """What a calibration file holds (``path`` is where it was read or written)."""

    created_utc: datetime
    sensor_serial: str
    tool_load: ToolLoad
    frames: WristFrames
    quality_limits: QualityLimits
    software_version: str
    description: str
    path: Path
    recording: str = ""  # the MCAP recording of the calibration motion and samples, when one was made

    @property
    def calibration_id(self) -> str:
        """The file's stem, the reference recordings store."""
        return self.path.stem


def software_version() -> str:
    try:
        return metadata.version(_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"


def _file_name(created_utc: datetime, attempt: int) -> str:
    stamp = created_utc.strftime("%Y%m%dT%H%M%SZ")
    return f"{FILE_PREFIX}{stamp}.json" if attempt == 1 else f"{FILE_PREFIX}{stamp}_{attempt}.json"


_NAME_PATTERN = re.compile(rf"^{FILE_PREFIX}(\d{{8}}T\d{{6}}Z)(?:_(\d+))?\.json$")


def _chronological_key(file: Path) -> tuple[str, int]:
    match = _NAME_PATTERN.match(file.name)
    if match is None:
        return ("", 0)
    return (match.group(1), int(match.group(2) or 1))


def _to_document(record: CalibrationRecord) -> dict[str, Any]:
    load = record.tool_load
    return {
        "format": FILE_FORMAT,
        "format_version": FORMAT_VERSION,
        "created_utc": record.created_utc.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
        "software_version": record.software_version,
        "sensor_serial": record.sensor_serial,
        "description": record.description,
        "recording": record.recording,
        "units": {"mass": "kg", "length": "m", "force": "N", "torque": "N*m", "gravity": "m/s^2"},
        "frames": {
            "T_flange_sensor": record.frames.T_flange_sensor.tolist(),
            "T_sensor_tool": record.frames.T_sensor_tool.tolist(),
        },
        "tool_load": {
            "mass_kg": load.mass_kg,
            "com_sensor_m": load.com_sensor_m.tolist(),
            "force_bias_n": load.force_bias_n.tolist(),
            "torque_bias_nm": load.torque_bias_nm.tolist(),
            "gravity_base_mps2": load.gravity_base_mps2.tolist(),
        },
        "fit": {
            "force_residual_rms_n": load.force_residual_rms_n,
            "torque_residual_rms_nm": load.torque_residual_rms_nm,
            "condition_number": load.condition_number,
            "pose_count": load.pose_count,
            "pose_residuals": load.pose_residuals.tolist(),
        },
        "quality_limits": asdict(record.quality_limits),
    }


def save_calibration(
    directory: str | os.PathLike[str],
    tool_load: ToolLoad,
    frames: WristFrames,
    sensor_serial: str,
    limits: QualityLimits = QualityLimits(),
    description: str = "",
    created_utc: datetime | None = None,
    recording: str = "",
) -> CalibrationRecord:
    """Write a new dated calibration file; refuse a fit that fails ``limits``.

    Raises :class:`FitQualityError` (nothing written) listing why the fit is
    refused, :class:`CalibrationFileError` if the file cannot be written.
    """
    problems = fit_quality_problems(tool_load, limits)
    if problems:
        raise FitQualityError("refusing to save the calibration: " + "; ".join(problems))
    if not sensor_serial.strip():
        raise CalibrationFileError("refusing to save the calibration: the sensor serial number is empty")
    created = (created_utc or datetime.now(timezone.utc)).astimezone(timezone.utc)
    folder = Path(directory)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CalibrationFileError(f"cannot create the calibration directory {folder}: {error}") from error
    draft = CalibrationRecord(
        created_utc=created,
        sensor_serial=sensor_serial,
        tool_load=tool_load,
        frames=frames,
        quality_limits=limits,
        software_version=software_version(),
        description=description,
        path=folder,
        recording=str(recording),
    )
    text = json.dumps(_to_document(draft), indent=2)
    temporary = folder / f".{FILE_PREFIX}{os.getpid()}.tmp"
    try:
        temporary.write_text(text, encoding="utf-8")
        for attempt in range(1, 1000):
            target = folder / _file_name(created, attempt)
            try:
                os.link(temporary, target)  # fails if the name exists: never overwrite
                break
            except FileExistsError:
                continue
        else:
            raise CalibrationFileError(f"no free calibration file name for {created} in {folder}")
    except OSError as error:
        raise CalibrationFileError(f"cannot write the calibration file in {folder}: {error}") from error
    finally:
        temporary.unlink(missing_ok=True)
    return replace(draft, path=target)


def _field(document: dict[str, Any], dotted: str, path: Path) -> Any:
    value: Any = document
    for key in dotted.split("."):
        if not isinstance(value, dict) or key not in value:
            raise CalibrationFileError(f"{path}: missing field '{dotted}'")
        value = value[key]
    return value


def _array(document: dict[str, Any], dotted: str, shape: tuple[int, ...], path: Path) -> np.ndarray:
    try:
        array = np.asarray(_field(document, dotted, path), dtype=float)
    except (TypeError, ValueError) as error:
        raise CalibrationFileError(f"{path}: field '{dotted}' is not numeric") from error
    if shape and array.shape != shape and not (shape[0] == -1 and array.shape[1:] == shape[1:]):
        raise CalibrationFileError(f"{path}: field '{dotted}' has shape {array.shape}, expected {shape}")
    return array


def load_calibration(path: str | os.PathLike[str]) -> CalibrationRecord:
    """Read a calibration file back; :class:`CalibrationFileError` names what is wrong."""
    file = Path(path)
    try:
        document = json.loads(file.read_text(encoding="utf-8"))
    except OSError as error:
        raise CalibrationFileError(f"cannot read calibration file {file}: {error}") from error
    except json.JSONDecodeError as error:
        raise CalibrationFileError(f"{file} is not valid JSON: {error}") from error
    if not isinstance(document, dict) or document.get("format") != FILE_FORMAT:
        raise CalibrationFileError(f"{file} is not a calibration file (format '{FILE_FORMAT}' expected)")
    if document.get("format_version") != FORMAT_VERSION:
        raise CalibrationFileError(
            f"{file}: format version {document.get('format_version')} is not supported (expected {FORMAT_VERSION})"
        )
    try:
        created = datetime.strptime(_field(document, "created_utc", file), "%Y-%m-%dT%H:%M:%S.%fZ")
        frames = WristFrames(
            T_flange_sensor=_array(document, "frames.T_flange_sensor", (4, 4), file),
            T_sensor_tool=_array(document, "frames.T_sensor_tool", (4, 4), file),
        )
        load = ToolLoad(
            mass_kg=float(_field(document, "tool_load.mass_kg", file)),
            com_sensor_m=_array(document, "tool_load.com_sensor_m", (3,), file),
            force_bias_n=_array(document, "tool_load.force_bias_n", (3,), file),
            torque_bias_nm=_array(document, "tool_load.torque_bias_nm", (3,), file),
            force_residual_rms_n=float(_field(document, "fit.force_residual_rms_n", file)),
            torque_residual_rms_nm=float(_field(document, "fit.torque_residual_rms_nm", file)),
            condition_number=float(_field(document, "fit.condition_number", file)),
            pose_residuals=_array(document, "fit.pose_residuals", (-1, 6), file),
            gravity_base_mps2=_array(document, "tool_load.gravity_base_mps2", (3,), file),
        )
        limits = QualityLimits(**_field(document, "quality_limits", file))
    except (TypeError, ValueError, FrameError) as error:
        raise CalibrationFileError(f"{file}: malformed calibration content: {error}") from error
    return CalibrationRecord(
        created_utc=created.replace(tzinfo=timezone.utc),
        sensor_serial=str(_field(document, "sensor_serial", file)),
        tool_load=load,
        frames=frames,
        quality_limits=limits,
        software_version=str(_field(document, "software_version", file)),
        description=str(document.get("description", "")),
        path=file,
        recording=str(document.get("recording", "")),
    )


def latest_calibration(directory: str | os.PathLike[str], sensor_serial: str | None = None) -> CalibrationRecord:
    """The newest calibration file in ``directory`` (optionally for one sensor)."""
    folder = Path(directory)
    candidates = sorted(folder.glob(f"{FILE_PREFIX}*.json"), key=_chronological_key, reverse=True)
    for file in candidates:
        record = load_calibration(file)
        if sensor_serial is None or record.sensor_serial == sensor_serial:
            return record
    which = f" for sensor {sensor_serial}" if sensor_serial else ""
    raise CalibrationFileError(f"no calibration file{which} in {folder}")
