"""A recorded run in Rerun.

:mod:`~edlc.replay.rerun.export` writes files, spawns the viewer, takes screenshots and documents
the entity paths; :mod:`~edlc.replay.rerun.log` logs every topic column-wise;
:mod:`~edlc.replay.rerun.tree` lays out the XBT design and colours it from ``/xbt/trace``.
Nothing is imported here: ``rerun`` is loaded only by the commands that use it.
"""
