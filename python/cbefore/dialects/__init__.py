"""MAVLink dialect XML shipped with cbefore (generated Python goes to a per-user cache dir).

See :func:`cbefore.sources.mavlink.load_dialect`.
"""
