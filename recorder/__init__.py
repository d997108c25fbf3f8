"""MCAP recording of the link's cycle stream, episodes with metadata, reading back, recovery and export.

Entry points: :class:`recorder.recorder.Recorder` (record episodes from the
link's ring), :func:`recorder.reader.load_episode` (aligned arrays),
:func:`recorder.recovery.recover_all` (start-up repair of crashed files) and
:func:`recorder.export.export_episodes` (LeRobot v3.0, HDF5, CSV).
"""
